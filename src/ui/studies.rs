//! The Studies tab: pick a study kind and a run, start it in the
//! background (a named thread; progress over a bounded channel; cancel by
//! a flag), and read its result: the study folder's `summary.md` as text
//! and its PNG figures as images.
//!
//! The study runs through one function, [`run_study_local`], a minimal loop
//! over [`Study::plan`] and [`Study::evaluate`] (rayon, a batch at a time
//! so progress and cancel come between batches) and then
//! [`Study::summarise`]. It stands in for the study runner
//! (`crate::study::runner::run_study`, with resuming, shards and one file
//! per evaluation), which is not on this branch: replace its body by a
//! call to `run_study` when merged; [`Progress`] mirrors the runner's.

use crate::study::{Evaluation, Plan, Study, StudyError};
use crossbeam_channel::{Receiver, Sender, bounded};
use eframe::egui;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// How far a study is (the runner's `Progress`, field for field).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Progress {
    pub done: usize,
    pub planned: usize,
    pub budget: Option<usize>,
    pub elapsed_s: f64,
    pub eta_s: Option<f64>,
    pub last: Option<Evaluation>,
}

/// Builds a study of a base run folder (on the study's thread: building
/// may track the run's video and solve it).
pub type MakeStudy = dyn Fn(&Path) -> Result<Box<dyn Study>, String> + Send + Sync;

/// A kind of study the tab offers.
#[derive(Clone)]
pub struct StudyKind {
    pub name: String,
    pub about: String,
    /// None: not in this build.
    pub make: Option<Arc<MakeStudy>>,
}

impl StudyKind {
    /// The kinds of the thesis's studies; those whose implementation is
    /// not in this build are listed, disabled.
    pub fn defaults() -> Vec<StudyKind> {
        let missing = |name: &str, about: &str| StudyKind {
            name: name.into(),
            about: about.into(),
            make: None,
        };
        vec![
            StudyKind {
                name: "uncertainty".into(),
                about: "the headline figures' spread over perturbed solves (tracking, pixel scale, tow-line speed)".into(),
                make: Some(Arc::new(make_uncertainty)),
            },
            missing("sweep", "one joint's amplitude scaled over a range (thesis ch. 5)"),
            missing("tuning", "the model's parameters against measured figures"),
            missing("montecarlo", "joint-angle perturbations (thesis ch. 6)"),
            missing("optimise", "Fourier coefficients searched through a surrogate (thesis ch. 7)"),
        ]
    }
}

fn make_uncertainty(dir: &Path) -> Result<Box<dyn Study>, String> {
    if dir.as_os_str().is_empty() {
        return Err("choose a run folder".into());
    }
    let input =
        crate::solve_run::input_from_run(dir, &Default::default()).map_err(|e| e.to_string())?;
    let base = crate::study::BaseRun::solve(input).map_err(|e| e.to_string())?;
    Ok(Box::new(crate::study::uncertainty::UncertaintyStudy {
        base,
        settings: Default::default(),
    }))
}

/// What a finished study leaves to show.
pub struct StudyResult {
    pub dir: PathBuf,
    pub summary: String,
    /// The folder's PNG figures, decoded.
    pub figures: Vec<(String, egui::ColorImage)>,
}

pub enum StudyEvent {
    Progress(Progress),
    Finished(Result<StudyResult, String>),
}

/// A study running on its thread.
pub struct StudyHandle {
    pub kind: String,
    pub out_dir: PathBuf,
    events: Receiver<StudyEvent>,
    cancel: Arc<AtomicBool>,
}

impl StudyHandle {
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::SeqCst);
    }
}

/// Starts `kind` on `base_dir` into `out_dir` on a named thread; `ctx` is
/// asked to repaint on each event.
pub fn start(
    kind: &StudyKind,
    base_dir: &Path,
    out_dir: &Path,
    ctx: &egui::Context,
) -> Result<StudyHandle, String> {
    let make = kind
        .make
        .clone()
        .ok_or_else(|| format!("{}: not in this build", kind.name))?;
    // Bounded: progress is dropped when the screen lags (the next one
    // says as much); the final event waits for room.
    let (tx, rx) = bounded::<StudyEvent>(64);
    let cancel = Arc::new(AtomicBool::new(false));
    let (base, out, stop, c) = (
        base_dir.to_path_buf(),
        out_dir.to_path_buf(),
        cancel.clone(),
        ctx.clone(),
    );
    std::thread::Builder::new()
        .name(format!("study-{}", kind.name))
        .spawn(move || {
            let r = run_thread(&*make, &base, &out, &stop, &tx, &c);
            let _ = tx.send(StudyEvent::Finished(r));
            c.request_repaint();
        })
        .map_err(|e| e.to_string())?;
    Ok(StudyHandle {
        kind: kind.name.clone(),
        out_dir: out_dir.to_path_buf(),
        events: rx,
        cancel,
    })
}

fn run_thread(
    make: &MakeStudy,
    base: &Path,
    out: &Path,
    stop: &AtomicBool,
    tx: &Sender<StudyEvent>,
    ctx: &egui::Context,
) -> Result<StudyResult, String> {
    let study = make(base)?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let summary = run_study_local(&*study, out, stop, &mut |p| {
        let _ = tx.try_send(StudyEvent::Progress(p.clone()));
        ctx.request_repaint();
    })
    .map_err(|e| e.to_string())?;
    Ok(StudyResult {
        dir: out.to_path_buf(),
        summary,
        figures: png_figures(out),
    })
}

/// The study's evaluations and summary: a stand-in for
/// `crate::study::runner::run_study` (replace by it when merged).
pub fn run_study_local(
    study: &dyn Study,
    dir: &Path,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
) -> Result<String, StudyError> {
    let t0 = Instant::now();
    let mut done: Vec<Evaluation> = Vec::new();
    let batch = rayon::current_num_threads().max(1);
    loop {
        let tasks = match study.plan(&done) {
            Plan::Finished => break,
            Plan::Evaluate(t) => t,
        };
        let todo: Vec<_> = tasks
            .into_iter()
            .filter(|t| !done.iter().any(|e| e.index == t.index))
            .collect();
        if todo.is_empty() {
            break;
        }
        let planned = done.len() + todo.len();
        for chunk in todo.chunks(batch) {
            if cancel.load(Ordering::SeqCst) {
                return Err(StudyError::Interrupted {
                    done: done.len(),
                    planned,
                });
            }
            let evals: Vec<Evaluation> = chunk.par_iter().map(|t| study.evaluate(t)).collect();
            done.extend(evals);
            let elapsed_s = t0.elapsed().as_secs_f64();
            let total = study.budget().unwrap_or(planned).max(done.len());
            progress(&Progress {
                done: done.len(),
                planned,
                budget: study.budget(),
                elapsed_s,
                eta_s: Some(elapsed_s / done.len() as f64 * (total - done.len()) as f64),
                last: done.last().cloned(),
            });
        }
        done.sort_by_key(|e| e.index);
    }
    study.summarise(&done, dir)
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
    /// The base run folder (empty: the feedback screen's run).
    pub base_dir: String,
    /// The study folder (empty: `<run>/studies/<kind>`).
    pub out_dir: String,
    pub running: Option<StudyHandle>,
    pub progress: Option<Progress>,
    /// The last study's summary, or why it stopped.
    pub outcome: Option<Result<String, String>>,
    pub result_dir: Option<PathBuf>,
    figures: Vec<(String, egui::TextureHandle)>,
}

impl Default for StudiesState {
    fn default() -> Self {
        Self {
            kinds: StudyKind::defaults(),
            pick: 0,
            base_dir: String::new(),
            out_dir: String::new(),
            running: None,
            progress: None,
            outcome: None,
            result_dir: None,
            figures: Vec::new(),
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
                StudyEvent::Progress(p) => self.progress = Some(p),
                StudyEvent::Finished(r) => finished = Some(r),
            }
        }
        if let Some(r) = finished {
            self.running = None;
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
                    self.outcome = Some(Ok(res.summary));
                }
                Err(e) => self.outcome = Some(Err(e)),
            }
        }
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
    let kind = st.kinds.get(st.pick).cloned();
    let out: PathBuf = if st.out_dir.trim().is_empty() {
        base.join("studies")
            .join(kind.as_ref().map_or("study", |k| k.name.as_str()))
    } else {
        PathBuf::from(st.out_dir.trim())
    };
    egui::Grid::new("study-form").num_columns(2).show(ui, |ui| {
        ui.label("study");
        ui.horizontal_wrapped(|ui| {
            for (i, k) in st.kinds.iter().enumerate() {
                let r = ui.add_enabled(
                    k.make.is_some(),
                    egui::Button::selectable(st.pick == i, &k.name),
                );
                let r = r.on_hover_text(&k.about);
                let r = if k.make.is_none() {
                    r.on_disabled_hover_text(format!("{}: not in this build", k.about))
                } else {
                    r
                };
                if r.clicked() {
                    st.pick = i;
                }
            }
        });
        ui.end_row();
        let l = ui.label("run folder");
        ui.add(
            egui::TextEdit::singleline(&mut st.base_dir)
                .hint_text(base.display().to_string())
                .desired_width(420.0),
        )
        .labelled_by(l.id);
        ui.end_row();
        let l = ui.label("study folder");
        ui.add(
            egui::TextEdit::singleline(&mut st.out_dir)
                .hint_text(out.display().to_string())
                .desired_width(420.0),
        )
        .labelled_by(l.id);
        ui.end_row();
    });
    ui.horizontal(|ui| {
        let can = st.running.is_none() && kind.as_ref().is_some_and(|k| k.make.is_some());
        if ui.add_enabled(can, egui::Button::new("Start")).clicked()
            && let Some(k) = &kind
        {
            st.progress = None;
            st.outcome = None;
            st.figures.clear();
            match start(k, &base, &out, &ctx) {
                Ok(h) => st.running = Some(h),
                Err(e) => st.outcome = Some(Err(e)),
            }
        }
        if let Some(h) = &st.running
            && ui.button("Cancel").clicked()
        {
            h.cancel();
        }
    });
    if let Some(h) = &st.running {
        let p = st.progress.clone().unwrap_or_default();
        let total = p.budget.unwrap_or(p.planned).max(1);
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
    } else if let Some(p) = &st.progress {
        ui.label(format!(
            "{} of {} evaluations in {:.1} s",
            p.done,
            p.budget.unwrap_or(p.planned),
            p.elapsed_s
        ));
    }
    match &st.outcome {
        None => {}
        Some(Err(e)) => {
            ui.colored_label(egui::Color32::RED, e);
        }
        Some(Ok(summary)) => {
            if let Some(d) = &st.result_dir {
                ui.small(format!("study folder {}", d.display()));
            }
            egui::ScrollArea::vertical()
                .id_salt("study-result")
                .show(ui, |ui| {
                    ui.add(egui::Label::new(egui::RichText::new(summary).monospace()).wrap());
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
