//! The coaches' feedback screen: the video frame beside velocity and force
//! with a cursor at the frame's time. The frame shown is the one whose
//! (LED-sync-corrected) timestamp is nearest the cursor. Play, pause, step,
//! scrub, speed, keys (space, ←/→ a frame, shift+←/→ a second); mean and
//! spread; the per-kick table; the solver's results once they exist.

use super::export;
use super::panel::{Command, PanelCtx};
use super::rundata::{FrameCache, Job, RunData, VideoDecoder, load_run, nearest_frame, poll_job};
use super::traces;
use eframe::egui;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub type Loaded = Result<(RunData, Option<VideoDecoder>), String>;

#[derive(Default)]
pub struct FeedbackState {
    pub run: Option<RunData>,
    pub loading: Option<Job<Loaded>>,
    pub frames: Option<FrameCache>,
    pub traces: traces::TraceState,
    pub playing: bool,
    /// The frame the cursor asks for (nearest stamp).
    pub wanted_frame: Option<usize>,
    /// The frame whose texture is drawn now.
    pub shown_frame: Option<usize>,
    pub results_checked: Option<Instant>,
    pub export: Option<Job<Result<Vec<PathBuf>, String>>>,
    pub export_msg: Option<String>,
    pub error: Option<String>,
    /// The solver's results of the open run.
    pub results: super::solver::RunResults,
}

impl FeedbackState {
    pub fn open(&mut self, dir: PathBuf, ctx: &egui::Context) {
        let c = ctx.clone();
        self.error = None;
        self.loading = Some(Job::spawn("open run", ctx, move || {
            let run = load_run(&dir)?;
            let dec = match &run.video {
                Some(p) => VideoDecoder::open(p, &c).ok(),
                None => None,
            };
            Ok((run, dec))
        }));
    }

    /// Picks up a finished load.
    pub fn poll(&mut self, ctx: &egui::Context) {
        match poll_job(&mut self.loading) {
            Some(Ok((run, dec))) => {
                self.results.reload(&run.dir, None, ctx);
                let (t0, _) = run.t_range();
                self.traces = traces::TraceState::default();
                self.traces.cursor_s = run.frame_t.first().copied().unwrap_or(t0).max(t0);
                if let Some(w) = &run.meta.mean_window {
                    self.traces.set_span(&run, w.from_s, w.to_s);
                }
                self.frames = dec.map(FrameCache::new);
                self.shown_frame = None;
                self.playing = false;
                self.run = Some(run);
            }
            Some(Err(e)) => self.error = Some(e),
            None => {}
        }
        if let Some(r) = poll_job(&mut self.export) {
            self.export_msg = Some(match r {
                Ok(files) => format!(
                    "exported: {}",
                    files
                        .iter()
                        .map(|f| f.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                Err(e) => format!("export failed: {e}"),
            });
        }
    }

    /// Moves the cursor to the frame `delta` frames from the current one.
    pub fn step_frames(&mut self, delta: i64) {
        let Some(run) = &self.run else { return };
        if run.frame_t.is_empty() {
            self.traces.cursor_s += delta as f64 * 0.02;
            return;
        }
        let i = nearest_frame(&run.frame_t, self.traces.cursor_s).unwrap_or(0) as i64;
        let j = (i + delta).clamp(0, run.frame_t.len() as i64 - 1) as usize;
        self.traces.cursor_s = run.frame_t[j];
    }

    fn clamp_cursor(&mut self) {
        if let Some(run) = &self.run {
            let (a, b) = run.t_range();
            self.traces.cursor_s = self.traces.cursor_s.clamp(a, b);
        }
    }
}

fn keys(ui: &egui::Ui, fb: &mut FeedbackState) {
    if ui.ctx().egui_wants_keyboard_input() {
        return;
    }
    let (space, left, right, shift, home, end) = ui.input(|i| {
        (
            i.key_pressed(egui::Key::Space),
            i.key_pressed(egui::Key::ArrowLeft),
            i.key_pressed(egui::Key::ArrowRight),
            i.modifiers.shift,
            i.key_pressed(egui::Key::Home),
            i.key_pressed(egui::Key::End),
        )
    });
    if space {
        fb.playing = !fb.playing;
    }
    if left || right {
        fb.playing = false;
        let dir = if right { 1.0 } else { -1.0 };
        if shift {
            fb.traces.cursor_s += dir;
            fb.clamp_cursor();
        } else {
            fb.step_frames(dir as i64);
        }
    }
    if let Some(run) = &fb.run {
        let (a, b) = run.t_range();
        if home {
            fb.traces.cursor_s = a;
        }
        if end {
            fb.traces.cursor_s = b;
        }
    }
}

pub fn show(ui: &mut egui::Ui, fb: &mut FeedbackState, cx: &mut PanelCtx) {
    fb.poll(ui.ctx());
    if fb.run.is_none() {
        ui.add_space(20.0);
        if let Some(j) = &fb.loading {
            ui.horizontal(|ui| {
                super::busy_mark(ui);
                ui.label(format!("{}…", j.what));
            });
        } else {
            ui.label(
                "No run open. Record one on the operator screen or pick one in the run browser.",
            );
        }
        if let Some(e) = &fb.error {
            ui.colored_label(egui::Color32::RED, e);
        }
        return;
    }
    keys(ui, fb);
    // Playback advances the cursor in real time × speed.
    if fb.playing {
        let dt = ui.input(|i| i.stable_dt).min(0.1) as f64;
        fb.traces.cursor_s += dt * cx.settings.playback_speed;
        let end = fb.run.as_ref().map(|r| r.t_range().1).unwrap_or(0.0);
        if fb.traces.cursor_s >= end {
            fb.traces.cursor_s = end;
            fb.playing = false;
        }
        ui.ctx().request_repaint();
    }
    // Another tool may solve the run: look for new results every 5 s.
    if fb
        .results_checked
        .is_none_or(|t| t.elapsed() > Duration::from_secs(5))
        && let Some(run) = &fb.run
    {
        fb.results_checked = Some(Instant::now());
        let on_disk = crate::solve_run::stored_results_count(&run.dir);
        if on_disk != fb.results.stored.len() {
            let d = run.dir.clone();
            fb.results.reload(&d, None, ui.ctx());
        }
    }
    top_bar(ui, fb, cx);
    let Some(run) = fb.run.as_ref() else { return };
    fb.wanted_frame = nearest_frame(&run.frame_t, fb.traces.cursor_s);
    egui::Panel::bottom("feedback-bottom")
        .resizable(true)
        .default_size(230.0)
        .show(ui, |ui| bottom(ui, fb, cx));
    let ctx = ui.ctx().clone();
    egui::Panel::left("feedback-video")
        .resizable(true)
        .default_size(ui.available_width() * 0.45)
        .max_size(ui.available_width() * 0.6)
        .show(ui, |ui| {
            video(ui, &ctx, fb, &mut cx.settings.playback_speed)
        });
    egui::CentralPanel::default().show(ui, |ui| {
        ui.horizontal(|ui| {
            ui.toggle_value(&mut fb.traces.span_tool, "Mean window (drag a span)");
            if fb.traces.span.is_some() && ui.button("Clear window").clicked() {
                fb.traces.clear_span();
            }
        });
        let h = ui.available_height() - 4.0;
        let Some(run) = fb.run.as_ref() else { return };
        traces::show(
            ui,
            "feedback",
            run,
            &mut fb.traces,
            h,
            fb.results.series.as_ref(),
        );
        if fb.traces.cursor_moved {
            fb.playing = false;
        }
    });
    if let Some((from_s, to_s)) = fb.traces.span_done.take()
        && let Some(run) = &fb.run
    {
        let dir = run.dir.clone();
        cx.send(Command::SaveMeanWindow { dir, from_s, to_s });
    }
    // Speed settings may have changed from the video panel.
}

fn top_bar(ui: &mut egui::Ui, fb: &mut FeedbackState, cx: &PanelCtx) {
    let ctx = ui.ctx().clone();
    let Some(run) = &fb.run else { return };
    ui.horizontal(|ui| {
        ui.heading(&run.meta.run_id);
        ui.label(format!(
            "athlete {} · {} · {:.1} s",
            run.meta.athlete_id, run.meta.description, run.meta.duration_s
        ));
        if let Some(n) = &run.opened_note {
            ui.colored_label(egui::Color32::from_rgb(200, 120, 0), n);
        }
        ui.separator();
        let busy = fb.export.is_some();
        let out = cx.settings.export_dir();
        if ui
            .add_enabled(!busy, egui::Button::new("Export PNG + SVG + PDF"))
            .on_hover_text(
                "the feedback screen as a 2400 px figure, as SVG, and a one-page PDF report",
            )
            .clicked()
        {
            let fig = export::FeedbackFigure::of(run, fb.traces.cursor_s, fb.traces.span)
                .with_series(run, fb.results.series.as_ref());
            let out = out.clone();
            fb.export = Some(Job::spawn("export figure", &ctx, move || fig.export(&out)));
        }
        if ui
            .add_enabled(!busy, egui::Button::new("Export CSV"))
            .clicked()
        {
            let (dir, id, out) = (run.dir.clone(), run.meta.run_id.clone(), out.clone());
            fb.export = Some(Job::spawn("export CSV", &ctx, move || {
                export::run_csv(&dir, &id, &out)
            }));
        }
        if ui
            .add_enabled(
                !busy && run.video.is_some(),
                egui::Button::new("Export video clip"),
            )
            .clicked()
        {
            let dir = run.dir.clone();
            let id = run.meta.run_id.clone();
            fb.export = Some(Job::spawn("export video", &ctx, move || {
                export::video_clip(&dir, &id, &out).map(|p| vec![p])
            }));
        }
        if busy {
            super::busy_mark(ui);
        }
    });
    if let Some(m) = &fb.export_msg {
        ui.label(m);
    }
}

fn video(ui: &mut egui::Ui, ctx: &egui::Context, fb: &mut FeedbackState, speed: &mut f64) {
    let Some(run) = fb.run.as_ref() else { return };
    let avail = ui.available_size();
    match (&mut fb.frames, fb.wanted_frame) {
        (Some(cache), Some(want)) => {
            let prefetch = if fb.playing { 3 } else { 1 };
            if let Some((shown, tex)) = cache.get(ctx, want, prefetch) {
                fb.shown_frame = Some(shown);
                let size = tex.size_vec2();
                let w = avail.x.min((avail.y - 110.0).max(100.0) * size.x / size.y);
                ui.add(
                    egui::Image::new(&tex).fit_to_exact_size(egui::vec2(w, w * size.y / size.x)),
                );
            } else {
                ui.allocate_space(egui::vec2(avail.x, avail.x * 0.75));
            }
            if fb.shown_frame != Some(want) {
                ui.ctx().request_repaint_after(Duration::from_millis(5));
            }
            let t = run.frame_t.get(want).copied().unwrap_or(0.0);
            ui.label(format!(
                "frame {} / {} at {:.3} s (cursor {:.3} s; sync offset {:+.1} ms{})",
                want,
                cache.frames(),
                t,
                fb.traces.cursor_s,
                run.sync_offset_s * 1e3,
                if run.meta.sync.verified {
                    ""
                } else {
                    ", NOT verified"
                }
            ));
            if let Some(e) = &cache.error {
                ui.colored_label(egui::Color32::RED, e);
            }
        }
        _ => {
            ui.label("no video in this run");
        }
    }
    let start = run.t_range().0;
    ui.horizontal(|ui| {
        if ui.button("|<").on_hover_text("start (Home)").clicked() {
            fb.traces.cursor_s = start;
        }
        if ui
            .button("< frame")
            .on_hover_text("previous frame (left arrow)")
            .clicked()
        {
            fb.playing = false;
            fb.step_frames(-1);
        }
        let label = if fb.playing { "Pause" } else { "Play" };
        if ui.button(label).on_hover_text("space").clicked() {
            fb.playing = !fb.playing;
        }
        if ui
            .button("frame >")
            .on_hover_text("next frame (right arrow)")
            .clicked()
        {
            fb.playing = false;
            fb.step_frames(1);
        }
        egui::ComboBox::new("speed", "speed")
            .selected_text(format!("×{speed}"))
            .show_ui(ui, |ui| {
                for v in [0.1, 0.25, 0.5, 1.0, 2.0] {
                    ui.selectable_value(speed, v, format!("×{v}"));
                }
            });
    });
    let Some(run) = fb.run.as_ref() else { return };
    let (a, b) = run.t_range();
    let mut c = fb.traces.cursor_s;
    ui.spacing_mut().slider_width = (avail.x - 180.0).max(80.0);
    if ui
        .add(egui::Slider::new(&mut c, a..=b).suffix(" s").text("scrub"))
        .changed()
    {
        fb.traces.cursor_s = c;
        fb.playing = false;
    }
    if let Some(v) = run.velocity_at(fb.traces.cursor_s) {
        ui.label(
            egui::RichText::new(format!(
                "{v:.2} m/s at {:.2} s · {:.2} m",
                fb.traces.cursor_s,
                run.distance_at(fb.traces.cursor_s).unwrap_or(f64::NAN)
            ))
            .size(18.0),
        );
    }
}

fn bottom(ui: &mut egui::Ui, fb: &mut FeedbackState, cx: &mut PanelCtx) {
    let Some(dir) = fb.run.as_ref().map(|r| r.dir.clone()) else {
        return;
    };
    egui::Panel::right("feedback-results")
        .resizable(true)
        .default_size(360.0)
        .show(ui, |ui| {
            ui.strong("Solver results");
            egui::ScrollArea::vertical()
                .id_salt("results")
                .show(ui, |ui| {
                    super::solver::results_panel(ui, &mut fb.results, &dir, cx)
                });
        });
    let Some(run) = fb.run.as_ref() else { return };
    ui.columns(2, |cols| {
        let ui = &mut cols[0];
        ui.strong("Mean and spread");
        let s = &run.meta.summary;
        let f = traces::figure;
        egui::Grid::new("fb-summary").num_columns(2).show(ui, |ui| {
            let v = (s.mean_velocity_m_s, s.sd_velocity_m_s);
            traces::mean_sd_row(ui, "velocity (run)", v, 3, "m/s");
            ui.label("min / max");
            ui.label(format!(
                "{} / {} m/s",
                f(s.min_velocity_m_s, 3),
                f(s.max_velocity_m_s, 3)
            ));
            ui.end_row();
            ui.label("distance");
            ui.label(format!("{} m", f(s.distance_m, 2)));
            ui.end_row();
            let force = (s.mean_force_n, s.sd_force_n);
            traces::mean_sd_row(ui, "force (run)", force, 1, "N");
        });
        if let Some(st) = &fb.traces.stats {
            ui.strong("Mean window");
            traces::stats_grid(ui, run, st);
        }
        let ui = &mut cols[1];
        ui.strong(format!("Kicks ({})", run.kicks.len()));
        egui::ScrollArea::vertical()
            .id_salt("kicks")
            .max_height(190.0)
            .show(ui, |ui| {
                egui::Grid::new("kick-table")
                    .striped(true)
                    .num_columns(5)
                    .show(ui, |ui| {
                        for h in [
                            "#",
                            "start (s)",
                            "duration (s)",
                            "rate (Hz)",
                            "mean v (m/s)",
                            "swing (m/s)",
                        ] {
                            ui.strong(h);
                        }
                        ui.end_row();
                        for (i, k) in run.kicks.iter().enumerate() {
                            let current =
                                fb.traces.cursor_s >= k.start_s && fb.traces.cursor_s < k.end_s;
                            let l = |ui: &mut egui::Ui, s: String| {
                                if current {
                                    ui.strong(s);
                                } else {
                                    ui.label(s);
                                }
                            };
                            l(ui, format!("{}", i + 1));
                            l(ui, format!("{:.2}", k.start_s));
                            l(ui, format!("{:.3}", k.duration_s));
                            l(ui, format!("{:.2}", k.rate_hz));
                            l(ui, format!("{:.3}", k.mean_velocity_m_s));
                            l(ui, format!("{:.3}", k.swing_m_s));
                            ui.end_row();
                        }
                    });
            });
    });
}
