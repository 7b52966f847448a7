//! The solver as the app sees it: the background queue (kinematics →
//! thrust → muscles after every run), each job's progress, the results of
//! a run (default and labelled) with their series for the plots, and the
//! re-solve form that keeps earlier results beside the new ones.

use super::panel::{Command, PanelCtx};
use super::rundata::{Job, poll_job};
use crate::model::quality::Verdict;
use crate::model::recruitment::Criterion;
use crate::run::results::results_dir;
use crate::run::results::{Figure, Results};
use crate::solve_run::queue::{SolverEvent, SolverQueue};
use crate::solve_run::stored_results;
use crate::solve_run::{RunSolveSettings, StoredResult};
use eframe::egui;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, Clone, PartialEq)]
pub enum TaskState {
    Queued,
    Running { fraction: f64, stage: String },
    Done { summary: String },
    Failed(String),
    Cancelled,
}

/// One submitted solve.
#[derive(Debug, Clone)]
pub struct SolveTask {
    pub job: u64,
    pub run_dir: PathBuf,
    pub settings: RunSolveSettings,
    pub state: TaskState,
    /// When the run was stopped (auto solves) or the job submitted.
    pub since: Instant,
    /// Seconds from `since` to the results.
    pub took_s: Option<f64>,
}

impl SolveTask {
    pub fn active(&self) -> bool {
        matches!(self.state, TaskState::Queued | TaskState::Running { .. })
    }
}

/// The series a result adds to the plots.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ResultSeries {
    pub thrust_t_s: Vec<f64>,
    pub thrust_n: Vec<f64>,
    pub activity_t_s: Vec<f64>,
    pub max_activity: Vec<f64>,
}

/// Reads named columns of a CSV written by the solver.
fn csv_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| format!("{}: empty", path.display()))?
        .split(',')
        .collect();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .ok_or_else(|| format!("{}: no column {n}", path.display()))
        })
        .collect::<Result<_, _>>()?;
    let mut cols = vec![Vec::new(); names.len()];
    for (row, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        for (c, &i) in idx.iter().enumerate() {
            let v = f
                .get(i)
                .and_then(|s| s.parse::<f64>().ok())
                .ok_or_else(|| format!("{}: bad line {}", path.display(), row + 2))?;
            cols[c].push(v);
        }
    }
    Ok(cols)
}

/// The thrust and largest-activity series of a result folder (activity is
/// absent when the muscle step did not run).
pub fn load_series(dir: &Path) -> Result<ResultSeries, String> {
    let th = csv_columns(&dir.join("thrust.csv"), &["t_s", "thrust_n"])?;
    let (activity_t_s, max_activity) = match csv_columns(
        &dir.join(crate::solve_run::MUSCLES_FILE),
        &["t_s", "max_activity"],
    ) {
        Ok(mut m) => (std::mem::take(&mut m[0]), std::mem::take(&mut m[1])),
        Err(_) => (Vec::new(), Vec::new()),
    };
    let mut th = th.into_iter();
    Ok(ResultSeries {
        thrust_t_s: th.next().unwrap_or_default(),
        thrust_n: th.next().unwrap_or_default(),
        activity_t_s,
        max_activity,
    })
}

type Loaded = (Vec<StoredResult>, usize, Option<ResultSeries>);

/// The series a screen may draw: an invalid result's thrust (or, when only
/// the muscle checks failed, its activity) is dropped, since a trace shows
/// its figures as numbers too.
fn trusted(mut s: ResultSeries, r: &Results) -> ResultSeries {
    if r.quality.verdict_of(Figure::MeanThrust) == Verdict::Invalid {
        s.thrust_t_s.clear();
        s.thrust_n.clear();
    }
    if r.quality.verdict_of(Figure::MeanMaxActivity) == Verdict::Invalid {
        s.activity_t_s.clear();
        s.max_activity.clear();
    }
    s
}

/// A run's results as the feedback screen shows them.
#[derive(Default)]
pub struct RunResults {
    pub run_dir: Option<PathBuf>,
    pub stored: Vec<StoredResult>,
    /// Index into `stored` of the result on screen.
    pub shown: usize,
    pub series: Option<ResultSeries>,
    loading: Option<Job<Loaded>>,
    series_job: Option<Job<Result<ResultSeries, String>>>,
    pub error: Option<String>,
    /// The re-solve form.
    pub form: RunSolveSettings,
    pub form_label: String,
    pub body_form: super::body_form::BodyForm,
}

impl RunResults {
    /// (Re)reads the run's stored results; keeps the shown label if it is
    /// still there, else shows `prefer` or the default.
    pub fn reload(&mut self, dir: &Path, prefer: Option<String>, ctx: &egui::Context) {
        let keep = prefer.or_else(|| {
            (self.run_dir.as_deref() == Some(dir))
                .then(|| self.stored.get(self.shown).and_then(|s| s.label.clone()))
                .flatten()
        });
        if self.run_dir.as_deref() != Some(dir) {
            self.stored.clear();
            self.series = None;
            self.shown = 0;
        }
        self.run_dir = Some(dir.to_path_buf());
        let d = dir.to_path_buf();
        self.loading = Some(Job::spawn("read results", ctx, move || {
            let stored = stored_results(&d);
            let pick = stored.iter().position(|s| s.label == keep).unwrap_or(0);
            let series = stored
                .get(pick)
                .and_then(|s| load_series(&s.dir).ok().map(|x| trusted(x, &s.results)));
            (stored, pick, series)
        }));
    }

    pub fn poll(&mut self) {
        if let Some((stored, pick, series)) = poll_job(&mut self.loading) {
            self.stored = stored;
            self.shown = pick;
            self.series = series;
        }
        match poll_job(&mut self.series_job) {
            Some(Ok(s)) => self.series = Some(s),
            Some(Err(e)) => {
                self.series = None;
                self.error = Some(e);
            }
            None => {}
        }
    }

    pub fn current(&self) -> Option<&StoredResult> {
        self.stored.get(self.shown)
    }

    fn show_index(&mut self, i: usize, ctx: &egui::Context) {
        if i == self.shown && self.series.is_some() {
            return;
        }
        self.shown = i;
        self.series = None;
        if let Some(s) = self.stored.get(i) {
            let d = s.dir.clone();
            let r = s.results.clone();
            self.series_job = Some(Job::spawn("read result series", ctx, move || {
                load_series(&d).map(|x| trusted(x, &r))
            }));
        }
    }
}

/// The queue the app owns: one worker, so a solve never competes with the
/// recorder for more than one core.
pub fn new_queue(ctx: &egui::Context) -> SolverQueue {
    let c = ctx.clone();
    SolverQueue::with_waker(
        1,
        16,
        // The solve, then its uncertainty (after the results are shown).
        Arc::new(crate::study::uncertainty::queue_job),
        Some(Arc::new(move || c.request_repaint())),
    )
}

/// Queues a solve of `dir`; the task list shows it. The error is the
/// status bar's message.
pub fn submit(
    queue: Option<&SolverQueue>,
    solves: &mut Vec<SolveTask>,
    dir: PathBuf,
    settings: RunSolveSettings,
    since: Instant,
) -> Result<(), String> {
    let Some(q) = queue else {
        return Err("the solver is not running".into());
    };
    let json = serde_json::to_value(&settings).unwrap_or(Value::Null);
    match q.submit(dir.clone(), settings.label.clone(), json) {
        Ok(job) => solves.push(SolveTask {
            job,
            run_dir: dir,
            settings,
            state: TaskState::Queued,
            since,
            took_s: None,
        }),
        Err(e) => return Err(format!("solver: {e}")),
    }
    while solves.len() > 50 {
        if let Some(i) = solves.iter().position(|t| !t.active()) {
            solves.remove(i);
        } else {
            break;
        }
    }
    Ok(())
}

/// What the queue's events of one frame mean for the rest of the app.
#[derive(Debug, Default)]
pub struct SolverNews {
    /// Status-bar messages (true: an error).
    pub messages: Vec<(bool, String)>,
    /// Stop-to-results times of the auto solves that finished, s.
    pub auto_took_s: Vec<f64>,
    /// The runs solved, with the label of their results.
    pub finished: Vec<(PathBuf, Option<String>)>,
}

/// Routes the queue's events into the task list (called once a frame).
pub fn poll_events(queue: Option<&SolverQueue>, solves: &mut [SolveTask]) -> SolverNews {
    let mut finished: Vec<(PathBuf, Option<String>)> = Vec::new();
    let mut messages: Vec<(bool, String)> = Vec::new();
    let mut auto_took: Vec<f64> = Vec::new();
    if let Some(q) = queue {
        for _ in 0..64 {
            let Ok(ev) = q.events().try_recv() else { break };
            let job = match &ev {
                SolverEvent::Started { job }
                | SolverEvent::Progress { job, .. }
                | SolverEvent::Finished { job, .. }
                | SolverEvent::Failed { job, .. }
                | SolverEvent::Cancelled { job }
                | SolverEvent::Updated { job, .. } => *job,
            };
            let Some(task) = solves.iter_mut().find(|t| t.job == job) else {
                continue;
            };
            let name = task
                .run_dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            match ev {
                SolverEvent::Started { .. } => {
                    task.state = TaskState::Running {
                        fraction: 0.0,
                        stage: "starting".into(),
                    }
                }
                SolverEvent::Progress {
                    fraction, stage, ..
                } => task.state = TaskState::Running { fraction, stage },
                SolverEvent::Finished { summary, .. } => {
                    let took = task.since.elapsed().as_secs_f64();
                    task.took_s = Some(took);
                    messages.push((
                        false,
                        format!(
                            "{name} solved ({}) {took:.1} s after {}",
                            task.settings.describe(),
                            if task.settings.label.is_none() {
                                "Stop"
                            } else {
                                "asking"
                            }
                        ),
                    ));
                    // Auto solves (no label) count from Stop.
                    if task.settings.label.is_none() {
                        auto_took.push(took);
                    }
                    task.state = TaskState::Done { summary };
                    finished.push((task.run_dir.clone(), task.settings.label.clone()));
                }
                SolverEvent::Failed { message, .. } => {
                    messages.push((true, format!("{name}: solve failed: {message}")));
                    task.state = TaskState::Failed(message);
                }
                SolverEvent::Cancelled { .. } => task.state = TaskState::Cancelled,
                // The results were rewritten after they were shown (their
                // uncertainty added): the screens read them again.
                SolverEvent::Updated { .. } => {
                    finished.push((task.run_dir.clone(), task.settings.label.clone()))
                }
            }
        }
    }
    SolverNews {
        messages,
        auto_took_s: auto_took,
        finished,
    }
}

/// The headline figures of one result (Table 5.1's quantities), as shown:
/// "—" for an invalid result.
pub fn headline_rows(r: &Results) -> Vec<(&'static str, String)> {
    Figure::HEADLINE
        .iter()
        .map(|&f| (f.label(), super::verdict::figure_text(r, f).0))
        .collect()
}

/// The feedback screen's results column: progress while a solve of this
/// run runs, the results with a picker between labelled solves, and the
/// re-solve form.
pub fn results_panel(ui: &mut egui::Ui, res: &mut RunResults, dir: &Path, cx: &mut PanelCtx) {
    let ctx = ui.ctx().clone();
    let mut cancel = None;
    for t in cx.solves.iter().filter(|t| t.run_dir == dir && t.active()) {
        ui.horizontal(|ui| {
            let (frac, stage) = match &t.state {
                TaskState::Running { fraction, stage } => (*fraction as f32, stage.clone()),
                _ => (0.0, "queued".to_string()),
            };
            ui.add(
                egui::ProgressBar::new(frac)
                    .desired_width(160.0)
                    .text(format!("{}: {stage}", t.settings.describe())),
            );
            if ui.small_button("Cancel").clicked() {
                cancel = Some(t.job);
            }
        });
    }
    if let Some(j) = cancel {
        cx.send(Command::CancelSolve(j));
    }
    for t in cx.solves.iter().filter(|t| t.run_dir == dir) {
        if let TaskState::Failed(m) = &t.state {
            ui.colored_label(
                egui::Color32::RED,
                format!("{}: {m}", t.settings.describe()),
            );
        }
    }
    res.poll();
    if res.stored.is_empty() {
        ui.label("no solver results yet");
    } else {
        let names: Vec<String> = res.stored.iter().map(|s| s.settings.describe()).collect();
        let mut pick = res.shown;
        egui::ComboBox::new("result-pick", "result")
            .selected_text(names.get(pick).cloned().unwrap_or_default())
            .show_ui(ui, |ui| {
                for (i, n) in names.iter().enumerate() {
                    ui.selectable_value(&mut pick, i, n);
                }
            });
        res.show_index(pick, &ctx);
        if let Some(cur) = res.current() {
            let r = &cur.results;
            super::verdict::badge(ui, r);
            egui::Grid::new("headline")
                .num_columns(2)
                .striped(true)
                .show(ui, |ui| {
                    for f in Figure::HEADLINE {
                        ui.label(f.label());
                        super::verdict::figure(ui, r, f, None);
                        ui.end_row();
                    }
                });
            if let Some(u) = &r.uncertainty {
                ui.small(format!(
                    "± : SD over {} perturbed solves of {} (tracking, pixel scale, tow-line speed){}",
                    u.solved,
                    u.n,
                    u.stopped.as_ref().map(|s| format!("; {s}")).unwrap_or_default()
                ));
            }
            ui.small("per kick (mean ± sd)");
            egui::Grid::new("per-kick")
                .num_columns(2)
                .striped(true)
                .show(ui, |ui| {
                    for (k, f) in [
                        ("thrust", Figure::MeanThrust),
                        ("peak thrust", Figure::PeakThrust),
                        ("W_O", Figure::WorkOut),
                        ("W_M", Figure::MuscleWork),
                        ("largest activity", Figure::MeanMaxActivity),
                        ("Strouhal", Figure::Strouhal),
                    ] {
                        let d = f.decimals();
                        if let Some((m, sd, n)) = r.per_kick(f) {
                            let l = ui.label(k);
                            if f == Figure::MeanMaxActivity {
                                l.on_hover_text(super::kicks::ACTIVITY_NOTE);
                            }
                            ui.label(format!("{m:.d$} ± {sd:.d$} {} ({n} kicks)", f.unit()));
                            ui.end_row();
                        }
                    }
                });
            super::verdict::details(ui, r, "result-quality");
            super::energy::details(ui, r, "result-energy");
            for n in &r.notes {
                ui.small(n);
            }
        }
    }
    ui.collapsing("Re-solve with other parameters", |ui| {
        egui::Grid::new("resolve").num_columns(2).show(ui, |ui| {
            ui.label("label");
            ui.text_edit_singleline(&mut res.form_label);
            ui.end_row();
            ui.label("strength scale");
            ui.add(
                egui::DragValue::new(&mut res.form.strength_scale)
                    .range(0.25..=4.0)
                    .speed(0.05),
            );
            ui.end_row();
            ui.label("recruitment");
            ui.horizontal(|ui| {
                let c = &mut res.form.recruitment.criterion;
                ui.selectable_value(c, Criterion::MinMax, "min/max");
                ui.selectable_value(c, Criterion::Polynomial, "polynomial");
                if *c == Criterion::Polynomial {
                    ui.add(
                        egui::DragValue::new(&mut res.form.recruitment.polynomial_power)
                            .range(1.0..=100.0)
                            .prefix("p = "),
                    );
                }
            });
            ui.end_row();
            ui.label("filter");
            ui.text_edit_singleline(&mut res.form.filter).on_hover_text(
                "kick4[:R]: fourth-order Butterworth at R × the kick frequency (the default, kick4:3); kick[:R]: second-order; butterworth[:HZ]: fixed cutoff (the thesis's 6 Hz); fourier[:N]: N harmonics of the kick; none",
            );
            ui.end_row();
            ui.label("");
            ui.checkbox(
                &mut res.form.keep_problems,
                "write each frame's recruitment problem (JSON)",
            );
            ui.end_row();
            ui.label("");
            ui.checkbox(
                &mut res.form.residual_reduction,
                "residual reduction (move the root path ≤ 2 cm to agree with the loads)",
            );
            ui.end_row();
        });
        let body_err = ui
            .collapsing("Body breadths", |ui| {
                super::body_form::ui(ui, &mut res.body_form)
            })
            .body_returned
            .flatten();
        let label = res.form_label.trim().to_string();
        let label_ok = results_dir(dir, Some(&label));
        if let Err(e) = &label_ok
            && !label.is_empty()
        {
            ui.colored_label(egui::Color32::RED, e);
        }
        if ui
            .add_enabled(
                label_ok.is_ok() && body_err.is_none(),
                egui::Button::new("Solve (results kept apart)"),
            )
            .on_hover_text("writes results/<label>/ in the run folder; other results stay")
            .clicked()
        {
            let mut settings = res.form.clone();
            settings.label = Some(label);
            settings.body = res.body_form.body().ok().flatten();
            cx.send(Command::Solve {
                dir: dir.to_path_buf(),
                settings: Box::new(settings),
                since: Instant::now(),
            });
        }
    });
}
