//! The run browser: sessions, athletes and runs from the data folders (the
//! truth; the database is an index), re-open any run, edit its comments
//! (saved atomically to run.json and re-indexed), and move a run to the
//! session's trash only after asking.

use super::panel::{Command, PanelCtx};
use super::rundata::{Job, poll_job};
use crate::run::db::{DB_FILE, Database};
use crate::run::layout::RUN_FILE;
use crate::run::results::{Figure, Results};
use crate::run::store::RunMeta;
use eframe::egui;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct RunEntry {
    pub session: String,
    pub session_dir: PathBuf,
    pub dir: PathBuf,
    pub meta: RunMeta,
    /// The default solve's record, where the run was solved.
    pub results: Option<Results>,
}

/// Every run folder under the data root, oldest first.
pub fn scan(root: &Path) -> Vec<RunEntry> {
    let mut out = Vec::new();
    let Ok(sessions) = std::fs::read_dir(root) else {
        return out;
    };
    for s in sessions.flatten() {
        let sp = s.path();
        if !sp.is_dir() || s.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let Ok(runs) = std::fs::read_dir(&sp) else {
            continue;
        };
        for r in runs.flatten() {
            let rp = r.path();
            if !rp.join(RUN_FILE).exists() {
                continue;
            }
            if let Ok(meta) = RunMeta::load(&rp) {
                out.push(RunEntry {
                    session: s.file_name().to_string_lossy().into_owned(),
                    session_dir: sp.clone(),
                    results: Results::read(&rp).ok(),
                    dir: rp,
                    meta,
                });
            }
        }
    }
    out.sort_by_cached_key(|e| {
        (
            e.meta.created_wall.clone(),
            crate::run::store::run_order_key(&e.meta.run_id),
        )
    });
    out
}

/// Saves new comments into run.json (atomic write) and the database.
pub fn save_comments(dir: &Path, comments: &str) -> Result<(), String> {
    let mut m = RunMeta::load(dir).map_err(|e| e.to_string())?;
    m.comments = comments.to_string();
    m.save(dir).map_err(|e| e.to_string())?;
    if let Some(session) = dir.parent()
        && let Some(root) = session.parent()
        && let Ok(db) = Database::open(&root.join(DB_FILE))
    {
        let _ = db.index_run(session, dir, &m);
    }
    Ok(())
}

/// Moves a run folder into `<session>/.trash/` (nothing is erased).
pub fn move_to_trash(dir: &Path) -> Result<PathBuf, String> {
    let session = dir.parent().ok_or("run folder has no session")?;
    let trash = session.join(".trash");
    std::fs::create_dir_all(&trash).map_err(|e| e.to_string())?;
    let to = trash.join(dir.file_name().ok_or("bad run folder")?);
    std::fs::rename(dir, &to).map_err(|e| e.to_string())?;
    Ok(to)
}

#[derive(Default)]
pub struct BrowserState {
    pub entries: Vec<RunEntry>,
    pub scanning: Option<Job<Vec<RunEntry>>>,
    pub athlete: String,
    pub session: String,
    pub selected: Option<PathBuf>,
    pub comments: String,
    pub saving: Option<Job<Result<(), String>>>,
    pub export: Option<Job<Result<Vec<PathBuf>, String>>>,
    pub message: Option<String>,
    pub confirm_trash: Option<PathBuf>,
    scanned_once: bool,
}

impl BrowserState {
    pub fn rescan(&mut self, root: &Path, ctx: &egui::Context) {
        let root = root.to_path_buf();
        self.scanning = Some(Job::spawn("scan runs", ctx, move || scan(&root)));
        self.scanned_once = true;
    }

    pub fn poll(&mut self, root: &Path, ctx: &egui::Context) {
        if !self.scanned_once {
            self.rescan(root, ctx);
        }
        if let Some(v) = poll_job(&mut self.scanning) {
            self.entries = v;
        }
        if let Some(r) = poll_job(&mut self.saving) {
            self.message = Some(match r {
                Ok(()) => "comments saved to run.json".into(),
                Err(e) => format!("could not save the comments: {e}"),
            });
            self.rescan(root, ctx);
        }
        if let Some(r) = poll_job(&mut self.export) {
            self.message = Some(match r {
                Ok(f) => format!(
                    "exported {}",
                    f.iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                Err(e) => format!("export failed: {e}"),
            });
        }
    }
}

/// The runs list: filters, comments, trash, the database export; Open
/// asks for the feedback screen.
pub fn show(ui: &mut egui::Ui, b: &mut BrowserState, cx: &mut PanelCtx) {
    let ctx = ui.ctx().clone();
    let root = cx.settings.data_root.clone();
    ui.horizontal(|ui| {
        ui.heading("Runs");
        ui.label(format!("in {}", root.display()));
        if ui.button("Refresh").clicked() {
            b.rescan(&root, &ctx);
        }
        if b.scanning.is_some() {
            super::busy_mark(ui);
        }
        let out = cx.settings.export_dir();
        if ui
            .add_enabled(
                b.export.is_none(),
                egui::Button::new("Export database (.xlsx)"),
            )
            .on_hover_text("one row per run with its headline figures")
            .clicked()
        {
            let entries = b.entries.clone();
            b.export = Some(Job::spawn("export xlsx", &ctx, move || {
                std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
                let p = out.join("poolside-runs.xlsx");
                super::export::database_xlsx(&entries, &p).map(|_| vec![p])
            }));
        }
    });
    let mut sessions: Vec<String> = b.entries.iter().map(|e| e.session.clone()).collect();
    sessions.dedup();
    let mut athletes: Vec<String> = b
        .entries
        .iter()
        .map(|e| e.meta.athlete_id.clone())
        .collect();
    athletes.sort();
    athletes.dedup();
    ui.horizontal(|ui| {
        egui::ComboBox::from_label("session")
            .selected_text(if b.session.is_empty() {
                "all"
            } else {
                &b.session
            })
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut b.session, String::new(), "all");
                for s in &sessions {
                    ui.selectable_value(&mut b.session, s.clone(), s);
                }
            });
        egui::ComboBox::from_label("athlete")
            .selected_text(if b.athlete.is_empty() {
                "all"
            } else {
                &b.athlete
            })
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut b.athlete, String::new(), "all");
                for a in &athletes {
                    ui.selectable_value(&mut b.athlete, a.clone(), a);
                }
            });
        ui.label(format!("{} runs", b.entries.len()));
    });
    if let Some(m) = &b.message {
        ui.label(m);
    }
    let mut open = None;
    egui::Panel::bottom("browser-edit")
        .resizable(true)
        .default_size(170.0)
        .show(ui, |ui| {
            let Some(sel) = b.selected.clone() else {
                ui.label("Select a run to edit its comments.");
                return;
            };
            let l = ui.strong(format!(
                "Comments for {}",
                sel.file_name()
                    .map(|n| n.to_string_lossy())
                    .unwrap_or_default()
            ));
            ui.add(
                egui::TextEdit::multiline(&mut b.comments)
                    .desired_rows(3)
                    .desired_width(f32::INFINITY),
            )
            .labelled_by(l.id);
            ui.horizontal(|ui| {
                if ui
                    .add_enabled(b.saving.is_none(), egui::Button::new("Save comments"))
                    .clicked()
                {
                    let (d, c) = (sel.clone(), b.comments.clone());
                    b.saving = Some(Job::spawn("save comments", &ctx, move || {
                        save_comments(&d, &c)
                    }));
                }
                if ui.button("Open on the feedback screen").clicked() {
                    open = Some(sel.clone());
                }
                if ui.button("Move to trash…").clicked() {
                    b.confirm_trash = Some(sel.clone());
                }
            });
        });
    egui::CentralPanel::default().show(ui, |ui| {
        egui::ScrollArea::both().show(ui, |ui| {
            egui::Grid::new("runs-table")
                .striped(true)
                .num_columns(13)
                .show(ui, |ui| {
                    for h in [
                        "",
                        "session",
                        "run",
                        "athlete",
                        "description",
                        "duration (s)",
                        "mean v (m/s)",
                        "distance (m)",
                        "sync",
                        "status",
                        "result",
                        "mean thrust",
                        "η_P",
                    ] {
                        ui.strong(h);
                    }
                    ui.end_row();
                    for e in b.entries.iter().rev() {
                        if (!b.session.is_empty() && e.session != b.session)
                            || (!b.athlete.is_empty() && e.meta.athlete_id != b.athlete)
                        {
                            continue;
                        }
                        if ui.button("Open").clicked() {
                            open = Some(e.dir.clone());
                        }
                        ui.label(&e.session);
                        let sel = b.selected.as_ref() == Some(&e.dir);
                        if ui.selectable_label(sel, &e.meta.run_id).clicked() {
                            b.selected = Some(e.dir.clone());
                            b.comments = e.meta.comments.clone();
                        }
                        ui.label(&e.meta.athlete_id);
                        ui.label(&e.meta.description);
                        ui.label(format!("{:.1}", e.meta.duration_s));
                        ui.label(
                            e.meta
                                .summary
                                .mean_velocity_m_s
                                .map(|v| format!("{v:.3}"))
                                .unwrap_or_else(|| "–".into()),
                        );
                        ui.label(
                            e.meta
                                .summary
                                .distance_m
                                .map(|v| format!("{v:.2}"))
                                .unwrap_or_else(|| "–".into()),
                        );
                        ui.label(if e.meta.sync.verified {
                            "verified"
                        } else {
                            "not verified"
                        });
                        ui.label(format!("{:?}", e.meta.status).to_lowercase());
                        match &e.results {
                            Some(r) => {
                                ui.colored_label(
                                    super::verdict::color(r.verdict()),
                                    r.verdict().as_str(),
                                )
                                .on_hover_text(super::verdict::line(r));
                                super::verdict::figure(ui, r, Figure::MeanThrust, None);
                                super::verdict::figure(ui, r, Figure::PropulsiveEfficiency, None);
                            }
                            None => {
                                ui.label("not solved");
                                ui.label("");
                                ui.label("");
                            }
                        }
                        ui.end_row();
                    }
                });
        });
    });
    if let Some(dir) = b.confirm_trash.clone() {
        let mut close = false;
        egui::Window::new("Move this run to the trash?")
            .collapsible(false)
            .show(&ctx, |ui| {
                ui.label(format!(
                    "{}\nwill move to its session's .trash folder (nothing is erased).",
                    dir.display()
                ));
                ui.horizontal(|ui| {
                    if ui.button("Move to trash").clicked() {
                        b.message = Some(match move_to_trash(&dir) {
                            Ok(p) => format!("moved to {}", p.display()),
                            Err(e) => format!("could not move: {e}"),
                        });
                        b.selected = None;
                        close = true;
                    }
                    if ui.button("Keep it").clicked() {
                        close = true;
                    }
                });
            });
        if close {
            b.confirm_trash = None;
            b.rescan(&root, &ctx);
        }
    }
    if let Some(d) = open {
        cx.send(Command::OpenInFeedback(d));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comments_are_saved_and_trash_moves() {
        let root = std::env::temp_dir().join(format!("poolside-browser-{}", std::process::id()));
        let run = root
            .join("2026-01-01_t")
            .join("2026-January-01_Athlete_A_001");
        std::fs::create_dir_all(&run).unwrap();
        let m = RunMeta {
            run_id: "2026-January-01_Athlete_A_001".into(),
            athlete_id: "A".into(),
            session: "2026-01-01_t".into(),
            ..Default::default()
        };
        m.save(&run).unwrap();
        assert_eq!(scan(&root).len(), 1);
        save_comments(&run, "good start, late breakout").unwrap();
        assert_eq!(
            RunMeta::load(&run).unwrap().comments,
            "good start, late breakout"
        );
        let to = move_to_trash(&run).unwrap();
        assert!(to.join(RUN_FILE).exists());
        assert_eq!(scan(&root).len(), 0);
        std::fs::remove_dir_all(&root).unwrap();
    }
}
