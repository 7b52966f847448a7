//! The Studies tab: pick a study kind, its options (the flags `poolside
//! study KIND` takes, parsed by the same code) and a run, start it in the
//! background (a named thread; progress over a bounded channel; cancel by
//! a flag), and read its result: the study folder's `summary.md` as text
//! and its PNG figures as images.
//!
//! The study is made through the one registry (`study::registry`) and run
//! by the study runner (`study::runner::run_study`): one file per
//! evaluation, so a cancelled study started again with the same options
//! and folder resumes where it stopped, and the folder is the same as the
//! command line's (`poolside study run DIR` resumes it there too).

use crate::study::Study;
use crate::study::registry::{self, BaseSpec};
use crate::study::runner::{self, Progress, RunOptions};
use crossbeam_channel::{Receiver, Sender, bounded};
use eframe::egui;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What a study is started with.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyRequest {
    pub kind: String,
    /// The base run folder.
    pub base_dir: PathBuf,
    /// The kind's command-line options.
    pub flags: String,
    pub seed: u64,
    /// The study folder.
    pub out_dir: PathBuf,
}

/// Builds a study (on the study's thread: building tracks the base run's
/// video and solves it) and writes its `study.json` in `out_dir`.
pub type MakeStudy = dyn Fn(&StudyRequest) -> Result<Box<dyn Study>, String> + Send + Sync;

/// A kind of study the tab offers.
#[derive(Clone)]
pub struct StudyKind {
    pub name: String,
    pub about: String,
    /// The options the tab starts with (the thesis's study, or a quicker
    /// one where the thesis's size would keep the deck laptop busy).
    pub default_flags: String,
    pub make: Arc<MakeStudy>,
}

impl StudyKind {
    /// Every kind of the registry.
    pub fn defaults() -> Vec<StudyKind> {
        registry::KINDS
            .iter()
            .map(|&(name, about)| StudyKind {
                name: name.into(),
                about: about.into(),
                default_flags: match name {
                    // Three strengths: a sweep of nothing is one solve.
                    "sweep" => "--strength-scale 0.8,1,1.2",
                    // The direct search's large budget is for the docs.
                    "optimise" => "--nsga2-evaluations 500",
                    _ => "",
                }
                .into(),
                make: Arc::new(make_from_registry),
            })
            .collect()
    }
}

fn make_from_registry(r: &StudyRequest) -> Result<Box<dyn Study>, String> {
    if r.base_dir.as_os_str().is_empty() {
        return Err("choose a run folder (or open a run on the Feedback tab)".into());
    }
    let settings = registry::settings_from_flags(&r.kind, &r.flags)?;
    let dir = std::path::absolute(&r.base_dir).map_err(|e| e.to_string())?;
    registry::create(
        &r.kind,
        settings,
        &BaseSpec::Run { dir },
        r.seed,
        &r.out_dir,
    )
}

/// What a finished study leaves to show.
pub struct StudyResult {
    pub dir: PathBuf,
    pub summary: String,
    /// The folder's PNG figures, decoded.
    pub figures: Vec<(String, egui::ColorImage)>,
}

pub enum StudyEvent {
    /// The base run is being tracked and solved.
    Preparing,
    Progress(Progress),
    Finished(Result<StudyResult, String>),
}

/// A study running on its thread.
pub struct StudyHandle {
    pub kind: String,
    pub out_dir: PathBuf,
    /// Worker threads it runs on.
    pub threads: usize,
    events: Receiver<StudyEvent>,
    cancel: Arc<AtomicBool>,
}

impl StudyHandle {
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::SeqCst);
    }
}

/// Worker threads for a study started from the app: every core but one,
/// which the screens (and a recorder) keep.
pub fn study_threads() -> usize {
    std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .saturating_sub(1)
        .max(1)
}

/// Starts `kind` as `req` asks on a named thread; `ctx` is asked to
/// repaint on each event.
pub fn start(
    kind: &StudyKind,
    req: StudyRequest,
    ctx: &egui::Context,
) -> Result<StudyHandle, String> {
    // Bounded: progress is dropped when the screen lags (the next one
    // says as much); the final event waits for room.
    let (tx, rx) = bounded::<StudyEvent>(64);
    let cancel = Arc::new(AtomicBool::new(false));
    let threads = study_threads();
    let (make, stop, c, out) = (
        kind.make.clone(),
        cancel.clone(),
        ctx.clone(),
        req.out_dir.clone(),
    );
    std::thread::Builder::new()
        .name(format!("study-{}", kind.name))
        .spawn(move || {
            let r = run_thread(&*make, &req, threads, &stop, &tx, &c);
            let _ = tx.send(StudyEvent::Finished(r));
            c.request_repaint();
        })
        .map_err(|e| e.to_string())?;
    Ok(StudyHandle {
        kind: kind.name.clone(),
        out_dir: out,
        threads,
        events: rx,
        cancel,
    })
}

fn run_thread(
    make: &MakeStudy,
    req: &StudyRequest,
    threads: usize,
    stop: &Arc<AtomicBool>,
    tx: &Sender<StudyEvent>,
    ctx: &egui::Context,
) -> Result<StudyResult, String> {
    let _ = tx.try_send(StudyEvent::Preparing);
    ctx.request_repaint();
    let study = make(req)?;
    let opts = RunOptions {
        shard: None,
        threads: Some(threads),
        cancel: Some(stop.clone()),
    };
    let report = runner::run_study(&*study, &req.out_dir, &opts, &mut |p| {
        let _ = tx.try_send(StudyEvent::Progress(p.clone()));
        ctx.request_repaint();
    })
    .map_err(|e| match e {
        crate::study::StudyError::Interrupted { done, planned } => format!(
            "stopped after {done} of {planned} evaluations; they are kept: Start with the same options and folder resumes (or `poolside study run {}`)",
            req.out_dir.display()
        ),
        e => e.to_string(),
    })?;
    Ok(StudyResult {
        dir: req.out_dir.clone(),
        summary: report
            .summary
            .unwrap_or_else(|| report.stopped.unwrap_or_default()),
        figures: png_figures(&req.out_dir),
    })
}

/// The PNG files directly in `dir`, by name, decoded (unreadable ones
/// left out).
fn png_figures(dir: &Path) -> Vec<(String, egui::ColorImage)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
        .collect();
    files.sort();
    files
        .into_iter()
        .filter_map(|p| {
            let img = decode_png(&p).ok()?;
            Some((p.file_name()?.to_string_lossy().into_owned(), img))
        })
        .collect()
}

fn decode_png(p: &Path) -> Result<egui::ColorImage, String> {
    let f = std::fs::File::open(p).map_err(|e| e.to_string())?;
    let mut d = png::Decoder::new(std::io::BufReader::new(f));
    d.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut r = d.read_info().map_err(|e| e.to_string())?;
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).map_err(|e| e.to_string())?;
    let (w, h) = (info.width as usize, info.height as usize);
    let px = &buf[..info.buffer_size()];
    let rgba: Vec<u8> = match info.color_type {
        png::ColorType::Rgba => px.to_vec(),
        png::ColorType::Rgb => px
            .chunks_exact(3)
            .flat_map(|c| [c[0], c[1], c[2], 255])
            .collect(),
        png::ColorType::Grayscale => px.iter().flat_map(|&g| [g, g, g, 255]).collect(),
        png::ColorType::GrayscaleAlpha => px
            .chunks_exact(2)
            .flat_map(|c| [c[0], c[0], c[0], c[1]])
            .collect(),
        png::ColorType::Indexed => return Err("indexed PNG not expanded".into()),
    };
    Ok(egui::ColorImage::from_rgba_unmultiplied([w, h], &rgba))
}

/// The tab's state.
pub struct StudiesState {
    pub kinds: Vec<StudyKind>,
    /// Index into `kinds`.
    pub pick: usize,
    /// Options per kind, as typed (kind name → flags).
    pub flags: std::collections::BTreeMap<String, String>,
    pub seed: u64,
    /// The base run folder (empty: the feedback screen's run).
    pub base_dir: String,
    /// The study folder (empty: `<run>/studies/<kind>`).
    pub out_dir: String,
    pub running: Option<StudyHandle>,
    /// The running study is still tracking and solving its base run.
    pub preparing: bool,
    pub progress: Option<Progress>,
    /// The last study's summary, or why it stopped.
    pub outcome: Option<Result<String, String>>,
    pub result_dir: Option<PathBuf>,
    figures: Vec<(String, egui::TextureHandle)>,
    summary_blocks: Vec<Block>,
}

impl Default for StudiesState {
    fn default() -> Self {
        Self {
            kinds: StudyKind::defaults(),
            pick: 0,
            flags: Default::default(),
            seed: 1,
            base_dir: String::new(),
            out_dir: String::new(),
            running: None,
            preparing: false,
            progress: None,
            outcome: None,
            result_dir: None,
            figures: Vec::new(),
            summary_blocks: Vec::new(),
        }
    }
}

impl StudiesState {
    /// Takes the running study's events.
    pub fn poll(&mut self, ctx: &egui::Context) {
        let Some(h) = &self.running else { return };
        let mut finished = None;
        while let Ok(ev) = h.events.try_recv() {
            match ev {
                StudyEvent::Preparing => self.preparing = true,
                StudyEvent::Progress(p) => {
                    self.preparing = false;
                    self.progress = Some(p)
                }
                StudyEvent::Finished(r) => finished = Some(r),
            }
        }
        if let Some(r) = finished {
            self.running = None;
            self.preparing = false;
            match r {
                Ok(res) => {
                    self.figures = res
                        .figures
                        .into_iter()
                        .map(|(name, img)| {
                            let tex = ctx.load_texture(
                                format!("study-{name}"),
                                img,
                                egui::TextureOptions::LINEAR,
                            );
                            (name, tex)
                        })
                        .collect();
                    self.result_dir = Some(res.dir);
                    self.summary_blocks = parse_summary(&res.summary);
                    self.outcome = Some(Ok(res.summary));
                }
                Err(e) => self.outcome = Some(Err(e)),
            }
        }
    }

    /// Starts `req` in the background, clearing the last outcome (the
    /// Start button; the walk-through).
    pub fn start(&mut self, kind: &StudyKind, req: StudyRequest, ctx: &egui::Context) {
        self.progress = None;
        self.outcome = None;
        self.figures.clear();
        self.summary_blocks.clear();
        match start(kind, req, ctx) {
            Ok(h) => self.running = Some(h),
            Err(e) => self.outcome = Some(Err(e)),
        }
    }

    /// The options of the kind picked (as typed, or its defaults).
    fn flags_of(&mut self, kind: &StudyKind) -> &mut String {
        self.flags
            .entry(kind.name.clone())
            .or_insert_with(|| kind.default_flags.clone())
    }
}

/// The tab; `run` is the feedback screen's run folder (the default base).
pub fn show(ui: &mut egui::Ui, st: &mut StudiesState, run: Option<&Path>) {
    let ctx = ui.ctx().clone();
    st.poll(&ctx);
    ui.heading("Studies");
    let base: PathBuf = if st.base_dir.trim().is_empty() {
        run.map(Path::to_path_buf).unwrap_or_default()
    } else {
        PathBuf::from(st.base_dir.trim())
    };
    let Some(kind) = st.kinds.get(st.pick).cloned() else {
        return;
    };
    let out: PathBuf = if st.out_dir.trim().is_empty() {
        base.join("studies").join(&kind.name)
    } else {
        PathBuf::from(st.out_dir.trim())
    };
    let idle = st.running.is_none();
    egui::Grid::new("study-form").num_columns(2).show(ui, |ui| {
        ui.label("study");
        ui.horizontal_wrapped(|ui| {
            for (i, k) in st.kinds.iter().enumerate() {
                let r = ui.add_enabled(idle, egui::Button::selectable(st.pick == i, &k.name));
                if r.on_hover_text(&k.about).clicked() {
                    st.pick = i;
                }
            }
        });
        ui.end_row();
        ui.label("");
        ui.small(&kind.about);
        ui.end_row();
        let l = ui.label("options");
        let flags = st.flags_of(&kind);
        ui.add_enabled(
            idle,
            egui::TextEdit::singleline(flags)
                .hint_text("the flags of `poolside study`, e.g. --repetitions 20")
                .desired_width(420.0),
        )
        .labelled_by(l.id)
        .on_hover_text(format!(
            "as on the command line: `poolside study {} --help` lists them",
            kind.name
        ));
        ui.end_row();
        let l = ui.label("seed");
        ui.add_enabled(idle, egui::DragValue::new(&mut st.seed))
            .labelled_by(l.id);
        ui.end_row();
        let l = ui.label("run folder");
        ui.add_enabled(
            idle,
            egui::TextEdit::singleline(&mut st.base_dir)
                .hint_text(base.display().to_string())
                .desired_width(420.0),
        )
        .labelled_by(l.id);
        ui.end_row();
        let l = ui.label("study folder");
        ui.add_enabled(
            idle,
            egui::TextEdit::singleline(&mut st.out_dir)
                .hint_text(out.display().to_string())
                .desired_width(420.0),
        )
        .labelled_by(l.id);
        ui.end_row();
    });
    let flags = st.flags_of(&kind).clone();
    // Checked as typed, so a wrong option shows before Start.
    let parsed = if registry::KINDS.iter().any(|k| k.0 == kind.name) {
        registry::settings_from_flags(&kind.name, &flags).map(|_| ())
    } else {
        Ok(())
    };
    if let Err(e) = &parsed {
        ui.colored_label(egui::Color32::RED, format!("options: {e}"));
    }
    let base_text = if base.as_os_str().is_empty() {
        "RUN_DIR".to_string()
    } else {
        base.display().to_string()
    };
    ui.small(format!(
        "the same from a terminal: poolside study {} --run {} --out {} --seed {}{}{}",
        kind.name,
        base_text,
        out.display(),
        st.seed,
        if flags.trim().is_empty() { "" } else { " " },
        flags.trim()
    ));
    ui.horizontal(|ui| {
        if ui
            .add_enabled(idle && parsed.is_ok(), egui::Button::new("Start"))
            .on_hover_text("a stopped study in the same folder, with the same options, resumes")
            .clicked()
        {
            let req = StudyRequest {
                kind: kind.name.clone(),
                base_dir: base.clone(),
                flags: flags.clone(),
                seed: st.seed,
                out_dir: out.clone(),
            };
            st.start(&kind, req, &ctx);
        }
        if let Some(h) = &st.running
            && ui.button("Stop").clicked()
        {
            h.cancel();
        }
    });
    if let Some(h) = &st.running {
        if st.preparing {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("tracking and solving the base run …");
            });
        }
        let p = st.progress.clone().unwrap_or_default();
        let total = p.budget.unwrap_or(p.planned).max(p.planned).max(1);
        ui.add(
            egui::ProgressBar::new(p.done as f32 / total as f32)
                .desired_width(420.0)
                .text(format!(
                    "{}: {} of {} evaluations{}",
                    h.kind,
                    p.done,
                    total,
                    p.eta_s
                        .map(|s| format!(", {s:.0} s left"))
                        .unwrap_or_default()
                )),
        );
        ui.small(format!(
            "on {} worker thread(s), one core left to the screens; a recording beside a study may drop frames: stop the study first",
            h.threads
        ));
    } else if let Some(p) = &st.progress {
        ui.label(format!(
            "{} of {} evaluations in {:.1} s",
            p.done,
            p.budget.unwrap_or(p.planned).max(p.planned),
            p.elapsed_s
        ));
    }
    match &st.outcome {
        None => {}
        Some(Err(e)) => {
            ui.colored_label(egui::Color32::RED, e);
        }
        Some(Ok(_)) => {
            if let Some(d) = &st.result_dir {
                ui.small(format!("study folder {}", d.display()));
            }
            egui::ScrollArea::vertical()
                .id_salt("study-result")
                .show(ui, |ui| {
                    summary_view(ui, &st.summary_blocks);
                    for (name, tex) in &st.figures {
                        ui.strong(name);
                        let size = tex.size_vec2();
                        let w = ui.available_width().min(size.x).max(1.0);
                        ui.image((tex.id(), egui::vec2(w, size.y * w / size.x.max(1.0))));
                    }
                });
        }
    }
}

/// One block of a study's `summary.md` as the tab draws it.
#[derive(Debug, Clone, PartialEq)]
enum Block {
    Heading(String),
    Strong(String),
    Bullet(String),
    Text(String),
    Space,
    /// Rows of cells, the header first (the `|---|` row left out).
    Table(Vec<Vec<String>>),
}

/// Headings, paragraphs and bullets as text, tables as grids (the Monte
/// Carlo's has nine columns, unreadable as raw pipes); image links left
/// out, the figures follow. Parsed once, when the study finishes.
fn parse_summary(md: &str) -> Vec<Block> {
    // The UI font has no combining macron: "T̄" would read as T.
    let md = md.replace("T\u{304}", "mean T");
    let plain = |s: &str| s.replace("**", "").replace('`', "");
    let is_rule = |c: &String| !c.is_empty() && c.chars().all(|ch| matches!(ch, '-' | ':'));
    let lines: Vec<&str> = md.lines().map(str::trim_end).collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        i += 1;
        if line.starts_with('|') {
            let mut rows = Vec::new();
            for l in std::iter::once(line).chain(
                lines[i..]
                    .iter()
                    .copied()
                    .take_while(|l| l.trim_start().starts_with('|')),
            ) {
                let l = l.trim().trim_start_matches('|').trim_end_matches('|');
                let cells: Vec<String> = l.split('|').map(|c| plain(c.trim())).collect();
                if !cells.iter().all(is_rule) {
                    rows.push(cells);
                }
            }
            i += lines[i..]
                .iter()
                .take_while(|l| l.trim_start().starts_with('|'))
                .count();
            out.push(Block::Table(rows));
        } else if let Some(h) = line.strip_prefix("# ") {
            out.push(Block::Heading(plain(h)));
        } else if let Some(h) = line.strip_prefix("## ").or(line.strip_prefix("### ")) {
            out.push(Block::Strong(plain(h)));
        } else if line.starts_with("![") {
        } else if let Some(b) = line.strip_prefix("- ") {
            out.push(Block::Bullet(plain(b)));
        } else if line.trim().is_empty() {
            out.push(Block::Space);
        } else {
            out.push(Block::Text(plain(line)));
        }
    }
    out
}

fn summary_view(ui: &mut egui::Ui, blocks: &[Block]) {
    let mut table_no = 0;
    for b in blocks {
        match b {
            Block::Heading(h) => {
                ui.heading(h);
            }
            Block::Strong(h) => {
                ui.strong(h);
            }
            Block::Bullet(t) => {
                ui.add(egui::Label::new(format!("• {t}")).wrap());
            }
            Block::Text(t) => {
                ui.add(egui::Label::new(t).wrap());
            }
            Block::Space => ui.add_space(4.0),
            Block::Table(rows) => {
                table_no += 1;
                egui::ScrollArea::horizontal()
                    .id_salt(("study-table", table_no))
                    .show(ui, |ui| {
                        egui::Grid::new(("study-grid", table_no))
                            .striped(true)
                            .show(ui, |ui| {
                                for (r, cells) in rows.iter().enumerate() {
                                    for c in cells {
                                        if r == 0 {
                                            ui.strong(c);
                                        } else {
                                            ui.label(c);
                                        }
                                    }
                                    ui.end_row();
                                }
                            });
                    });
                ui.add_space(6.0);
            }
        }
    }
}
