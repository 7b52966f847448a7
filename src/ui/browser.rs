//! The run browser: sessions, athletes and runs from the data folders (the
//! truth; the database is an index) with their headline figures (each
//! run's results.json); sort by any column, filter by athlete, session,
//! verdict and text; the chosen athlete's trend across sessions
//! (`trends.rs`); re-open any run, edit its comments (saved atomically to
//! run.json and re-indexed), and move a run to the session's trash only
//! after asking.

use super::panel::{Command, PanelCtx};
use super::rundata::{Job, poll_job};
use super::trends::Headline;
use crate::model::quality::Verdict;
use crate::run::db::{DB_FILE, Database};
use crate::run::layout::RUN_FILE;
use crate::run::results::{Figure, Results};
use crate::run::store::{RunMeta, run_order_key};
use eframe::egui;
use std::cmp::Ordering;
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

/// A runs-table column: its header, and how it sorts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Column {
    /// When the run was made (its creation time).
    #[default]
    Date,
    Session,
    Run,
    Athlete,
    Description,
    Duration,
    Distance,
    Sync,
    Status,
    Verdict,
    Figure(Headline),
}

impl Column {
    /// The table's columns, left to right.
    pub const ALL: [Column; 14] = [
        Column::Date,
        Column::Session,
        Column::Run,
        Column::Athlete,
        Column::Description,
        Column::Duration,
        Column::Figure(Headline::MeanVelocity),
        Column::Distance,
        Column::Sync,
        Column::Status,
        Column::Verdict,
        Column::Figure(Headline::MeanThrust),
        Column::Figure(Headline::Efficiency),
        Column::Figure(Headline::KickFrequency),
    ];

    pub fn header(self) -> String {
        match self {
            Column::Date => "date".into(),
            Column::Session => "session".into(),
            Column::Run => "run".into(),
            Column::Athlete => "athlete".into(),
            Column::Description => "description".into(),
            Column::Duration => "duration (s)".into(),
            Column::Distance => "distance (m)".into(),
            Column::Sync => "sync verified".into(),
            Column::Status => "status".into(),
            Column::Verdict => "verdict".into(),
            Column::Figure(h) => h.short_header().into(),
        }
    }
}

/// The order of the table: a column, and which way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sort {
    pub column: Column,
    pub descending: bool,
}

impl Default for Sort {
    /// Newest first.
    fn default() -> Self {
        Self {
            column: Column::Date,
            descending: true,
        }
    }
}

impl Sort {
    /// A click on `c`'s header: that column, or the other way if it is
    /// the column already.
    pub fn clicked(self, c: Column) -> Self {
        if self.column == c {
            Self {
                column: c,
                descending: !self.descending,
            }
        } else {
            Self {
                column: c,
                descending: false,
            }
        }
    }
}

/// Which verdicts the table lists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VerdictFilter {
    #[default]
    All,
    Is(Verdict),
    NotSolved,
}

impl VerdictFilter {
    pub const ALL: [VerdictFilter; 5] = [
        VerdictFilter::All,
        VerdictFilter::Is(Verdict::Valid),
        VerdictFilter::Is(Verdict::Questionable),
        VerdictFilter::Is(Verdict::Invalid),
        VerdictFilter::NotSolved,
    ];

    pub fn label(self) -> &'static str {
        match self {
            VerdictFilter::All => "any verdict",
            VerdictFilter::Is(v) => v.as_str(),
            VerdictFilter::NotSolved => "not solved",
        }
    }

    fn keeps(self, e: &RunEntry) -> bool {
        match self {
            VerdictFilter::All => true,
            VerdictFilter::Is(v) => e.results.as_ref().is_some_and(|r| r.verdict() == v),
            VerdictFilter::NotSolved => e.results.is_none(),
        }
    }
}

/// What the table lists: "" for any athlete or session; `text` is looked
/// for (any case) in the description (the technique), the comments and
/// the run's name.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Filter {
    pub athlete: String,
    pub session: String,
    pub text: String,
    pub verdict: VerdictFilter,
}

impl Filter {
    pub fn keeps(&self, e: &RunEntry) -> bool {
        let text = self.text.trim().to_lowercase();
        (self.athlete.is_empty() || e.meta.athlete_id == self.athlete)
            && (self.session.is_empty() || e.session == self.session)
            && self.verdict.keeps(e)
            && (text.is_empty()
                || [&e.meta.description, &e.meta.comments, &e.meta.run_id]
                    .iter()
                    .any(|s| s.to_lowercase().contains(&text)))
    }
}

/// A verdict's rank in the table: valid first, unsolved last.
fn verdict_rank(e: &RunEntry) -> u8 {
    match e.results.as_ref().map(|r| r.verdict()) {
        Some(Verdict::Valid) => 0,
        Some(Verdict::Questionable) => 1,
        Some(Verdict::Invalid) => 2,
        None => 3,
    }
}

/// Compares two runs by `c`, ascending; a missing number sorts after
/// every number either way (see [`rows`]).
fn compare(c: Column, a: &RunEntry, b: &RunEntry) -> Ordering {
    let (ma, mb) = (&a.meta, &b.meta);
    let by_date = || {
        (&ma.created_wall, run_order_key(&ma.run_id))
            .cmp(&(&mb.created_wall, run_order_key(&mb.run_id)))
    };
    let by_num = |x: Option<f64>, y: Option<f64>| x.unwrap_or(0.0).total_cmp(&y.unwrap_or(0.0));
    let o = match c {
        Column::Date => Ordering::Equal,
        Column::Session => a.session.cmp(&b.session),
        Column::Run => run_order_key(&ma.run_id).cmp(&run_order_key(&mb.run_id)),
        Column::Athlete => ma.athlete_id.cmp(&mb.athlete_id),
        Column::Description => ma
            .description
            .to_lowercase()
            .cmp(&mb.description.to_lowercase()),
        Column::Duration => ma.duration_s.total_cmp(&mb.duration_s),
        Column::Distance => by_num(ma.summary.distance_m, mb.summary.distance_m),
        Column::Sync => ma.sync.verified.cmp(&mb.sync.verified),
        Column::Status => format!("{:?}", ma.status).cmp(&format!("{:?}", mb.status)),
        Column::Verdict => verdict_rank(a).cmp(&verdict_rank(b)),
        Column::Figure(h) => by_num(h.value(a).map(|v| v.0), h.value(b).map(|v| v.0)),
    };
    o.then_with(by_date)
}

/// Whether `e` has no value in a numeric column (listed last).
fn missing(c: Column, e: &RunEntry) -> bool {
    match c {
        Column::Distance => e.meta.summary.distance_m.is_none(),
        Column::Figure(h) => h.value(e).is_none(),
        _ => false,
    }
}

/// The table's rows: indices into `entries` that `f` keeps, in `s`'s
/// order; runs without the sorted figure come last whichever the way.
pub fn rows(entries: &[RunEntry], f: &Filter, s: Sort) -> Vec<usize> {
    let mut v: Vec<usize> = (0..entries.len())
        .filter(|&i| f.keeps(&entries[i]))
        .collect();
    v.sort_by(|&i, &j| {
        let (a, b) = (&entries[i], &entries[j]);
        missing(s.column, a)
            .cmp(&missing(s.column, b))
            .then_with(|| {
                let o = compare(s.column, a, b);
                if s.descending { o.reverse() } else { o }
            })
    });
    v
}

#[derive(Default)]
pub struct BrowserState {
    pub entries: Vec<RunEntry>,
    pub scanning: Option<Job<Vec<RunEntry>>>,
    pub filter: Filter,
    pub sort: Sort,
    /// The figure the athlete's trend plots.
    pub trend: Headline,
    /// The trend is shown (when one athlete is chosen).
    pub show_trend: bool,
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
            self.show_trend = true;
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

/// A filter's choice among `options` ("" for all).
fn choose(ui: &mut egui::Ui, label: &str, value: &mut String, options: &[String]) {
    egui::ComboBox::from_label(label)
        .selected_text(if value.is_empty() {
            "all"
        } else {
            value.as_str()
        })
        .show_ui(ui, |ui| {
            ui.selectable_value(value, String::new(), "all");
            for s in options {
                ui.selectable_value(value, s.clone(), s);
            }
        });
}

/// The runs list: filters, sortable columns, the chosen athlete's trend,
/// comments, trash, the database export; Open asks for the feedback
/// screen.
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
    sessions.sort();
    sessions.dedup();
    let mut athletes: Vec<String> = b
        .entries
        .iter()
        .map(|e| e.meta.athlete_id.clone())
        .collect();
    athletes.sort();
    athletes.dedup();
    let rows = rows(&b.entries, &b.filter, b.sort);
    ui.horizontal_wrapped(|ui| {
        choose(ui, "athlete", &mut b.filter.athlete, &athletes);
        choose(ui, "session", &mut b.filter.session, &sessions);
        egui::ComboBox::from_label("verdict")
            .selected_text(b.filter.verdict.label())
            .show_ui(ui, |ui| {
                for v in VerdictFilter::ALL {
                    ui.selectable_value(&mut b.filter.verdict, v, v.label());
                }
            });
        let l = ui.label("search");
        ui.add(
            egui::TextEdit::singleline(&mut b.filter.text)
                .hint_text("technique, description, comments")
                .desired_width(220.0),
        )
        .labelled_by(l.id);
        if b.filter != Filter::default() && ui.button("Clear filters").clicked() {
            b.filter = Filter::default();
        }
        ui.label(format!("{} of {} runs", rows.len(), b.entries.len()));
    });
    if let Some(m) = &b.message {
        ui.label(m);
    }
    let mut open = None;
    egui::Panel::bottom("browser-edit")
        .resizable(true)
        .default_size(150.0)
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
    let athlete = b.filter.athlete.clone();
    if !athlete.is_empty() {
        egui::Panel::top("browser-trend")
            .resizable(false)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.toggle_value(&mut b.show_trend, format!("Trend of {athlete}"))
                        .on_hover_text("the athlete's runs across every session, in date order");
                    if b.show_trend {
                        egui::ComboBox::from_label("figure")
                            .selected_text(b.trend.header())
                            .show_ui(ui, |ui| {
                                for h in Headline::ALL {
                                    ui.selectable_value(&mut b.trend, h, h.header());
                                }
                            });
                    }
                });
                if b.show_trend {
                    let pts = super::trends::series(&b.entries, &athlete, b.trend);
                    let h = (ui.ctx().content_rect().height() * 0.28).clamp(160.0, 320.0);
                    super::trends::show(ui, &pts, b.trend, h);
                }
            });
    }
    egui::CentralPanel::default().show(ui, |ui| {
        table(ui, b, &rows, &mut open);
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

/// A small triangle after the sorted column's header: up for ascending,
/// down for descending (the default font has no arrow glyphs).
fn sort_mark(ui: &mut egui::Ui, descending: bool) {
    let (r, _) = ui.allocate_exact_size(egui::vec2(10.0, 10.0), egui::Sense::hover());
    let (c, h) = (r.center(), 4.0);
    let (tip, base) = if descending { (h, -h) } else { (-h, h) };
    ui.painter().add(egui::Shape::convex_polygon(
        vec![
            c + egui::vec2(0.0, tip),
            c + egui::vec2(h, base),
            c + egui::vec2(-h, base),
        ],
        ui.visuals().strong_text_color(),
        egui::Stroke::NONE,
    ));
}

/// The runs table: a header button per column (a click sorts by it, again
/// the other way), then the rows.
fn table(ui: &mut egui::Ui, b: &mut BrowserState, rows: &[usize], open: &mut Option<PathBuf>) {
    let cols = &Column::ALL;
    egui::ScrollArea::both().show(ui, |ui| {
        egui::Grid::new("runs-table")
            .striped(true)
            .num_columns(cols.len() + 1)
            .show(ui, |ui| {
                ui.label("");
                for &c in cols {
                    let on = b.sort.column == c;
                    let r = ui
                        .horizontal(|ui| {
                            let r = ui
                                .selectable_label(on, egui::RichText::new(c.header()).strong())
                                .on_hover_text("sort by this column (again: the other way)");
                            if on {
                                sort_mark(ui, b.sort.descending);
                            }
                            r
                        })
                        .inner;
                    if r.clicked() {
                        b.sort = b.sort.clicked(c);
                    }
                }
                ui.end_row();
                for &i in rows {
                    let e = &b.entries[i];
                    if ui.button("Open").clicked() {
                        *open = Some(e.dir.clone());
                    }
                    ui.label(super::trends::date_of(e))
                        .on_hover_text(&e.meta.created_wall);
                    ui.label(&e.session);
                    let sel = b.selected.as_ref() == Some(&e.dir);
                    // The number (the folder's long name, which repeats the
                    // date and the athlete, on hover).
                    let name = if e.meta.number > 0 {
                        e.meta.number.to_string()
                    } else {
                        e.meta.run_id.clone()
                    };
                    if ui
                        .selectable_label(sel, name)
                        .on_hover_text(&e.meta.run_id)
                        .clicked()
                    {
                        b.selected = Some(e.dir.clone());
                        b.comments = e.meta.comments.clone();
                    }
                    ui.label(&e.meta.athlete_id);
                    ui.label(&e.meta.description);
                    ui.label(format!("{:.1}", e.meta.duration_s));
                    ui.label(Headline::MeanVelocity.text(e));
                    ui.label(
                        e.meta
                            .summary
                            .distance_m
                            .map(|v| format!("{v:.2}"))
                            .unwrap_or_else(|| "–".into()),
                    );
                    ui.label(if e.meta.sync.verified { "yes" } else { "no" });
                    ui.label(format!("{:?}", e.meta.status).to_lowercase());
                    match &e.results {
                        Some(r) => {
                            ui.colored_label(
                                super::verdict::color(r.verdict()),
                                r.verdict().as_str(),
                            )
                            .on_hover_text(super::verdict::line(r));
                            for h in [
                                Headline::MeanThrust,
                                Headline::Efficiency,
                                Headline::KickFrequency,
                            ] {
                                let f = h.figure().unwrap_or(Figure::MeanThrust);
                                let l = ui.label(h.text(e));
                                if r.quality.verdict_of(f) != Verdict::Valid {
                                    l.on_hover_text(r.quality.reason_of(f));
                                }
                            }
                        }
                        None => {
                            ui.label("not solved");
                            for _ in 0..3 {
                                ui.label("");
                            }
                        }
                    }
                    ui.end_row();
                }
            });
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::quality::{Check, Quality};

    fn entry(
        athlete: &str,
        session: &str,
        n: u32,
        description: &str,
        thrust: Option<f64>,
    ) -> RunEntry {
        RunEntry {
            session: session.into(),
            session_dir: session.into(),
            dir: format!("{session}/{athlete}{n}").into(),
            meta: RunMeta {
                run_id: format!("2026-January-01_Athlete_{athlete}_{n:03}"),
                number: n,
                athlete_id: athlete.into(),
                description: description.into(),
                created_wall: format!("2026-01-01T10:{n:02}:00Z"),
                ..Default::default()
            },
            results: thrust.map(|t| Results {
                mean_thrust_n: Some(t),
                quality: Quality::from_checks(Vec::new()),
                ..Default::default()
            }),
        }
    }

    fn numbers(e: &[RunEntry], rows: &[usize]) -> Vec<u32> {
        rows.iter().map(|&i| e[i].meta.number).collect()
    }

    #[test]
    fn rows_sort_by_a_column_each_way_with_the_missing_last() {
        let mut e = vec![
            entry("A", "s1", 1, "T2 kick", Some(40.0)),
            entry("A", "s1", 2, "T1 kick", None),
            entry("B", "s2", 3, "t2 dolphin", Some(55.0)),
            entry("B", "s2", 4, "glide", Some(30.0)),
        ];
        // Run 4's solve is invalid: its thrust neither shown nor ranked.
        e[3].results.as_mut().unwrap().quality = Quality::from_checks(vec![Check {
            outcome: Verdict::Invalid,
            ..Default::default()
        }]);
        let all = Filter::default();
        assert_eq!(numbers(&e, &rows(&e, &all, Sort::default())), [4, 3, 2, 1]);
        let thrust = Column::Figure(Headline::MeanThrust);
        let up = Sort::default().clicked(thrust);
        assert!(!up.descending);
        assert_eq!(numbers(&e, &rows(&e, &all, up)), [1, 3, 2, 4]);
        let down = up.clicked(thrust);
        assert!(down.descending);
        // The ties (the two without a thrust) by date, the same way.
        assert_eq!(numbers(&e, &rows(&e, &all, down)), [3, 1, 4, 2]);
        let by_verdict = Sort::default().clicked(Column::Verdict);
        assert_eq!(numbers(&e, &rows(&e, &all, by_verdict)), [1, 3, 4, 2]);
        let by_text = Sort::default().clicked(Column::Description);
        assert_eq!(
            numbers(&e, &rows(&e, &all, by_text)),
            [4, 2, 3, 1],
            "any case"
        );
    }

    #[test]
    fn filters_narrow_the_rows() {
        let e = vec![
            entry("A", "s1", 1, "T2 kick", Some(40.0)),
            entry("A", "s2", 2, "T1 kick", None),
            entry("B", "s2", 3, "t2 dolphin", Some(55.0)),
        ];
        let s = Sort::default().clicked(Column::Run);
        let f = |f: Filter| numbers(&e, &rows(&e, &f, s));
        let text = |t: &str| Filter {
            text: t.into(),
            ..Default::default()
        };
        assert_eq!(f(text("t2")), [1, 3], "any case");
        assert_eq!(f(text("  DOLPHIN ")), [3]);
        assert_eq!(f(text("athlete_a")), [1, 2], "the run's name too");
        let athlete = Filter {
            athlete: "A".into(),
            ..Default::default()
        };
        assert_eq!(f(athlete.clone()), [1, 2]);
        assert_eq!(
            f(Filter {
                session: "s2".into(),
                ..athlete
            }),
            [2]
        );
        let verdict = |v| Filter {
            verdict: v,
            ..Default::default()
        };
        assert_eq!(f(verdict(VerdictFilter::NotSolved)), [2]);
        assert_eq!(f(verdict(VerdictFilter::Is(Verdict::Valid))), [1, 3]);
        assert!(f(verdict(VerdictFilter::Is(Verdict::Invalid))).is_empty());
    }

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
