//! The coaches' feedback screen: the video frame beside velocity and force
//! with a cursor at the frame's time. The frame shown is the one whose
//! (LED-sync-corrected) timestamp is nearest the cursor. The video's
//! transport (J/K/L, frame steps, 0.1×–2×, loops) is `video_controls.rs`,
//! its zoom and pan `video_view.rs`; mean and spread; the per-kick table;
//! the solver's results once they exist.

use super::export;
use super::panel::{Command, PanelCtx};
use super::rundata::{FrameCache, Job, RunData, VideoDecoder, load_run, nearest_frame, poll_job};
use super::traces;
use super::{playback, video_controls, video_view};
use eframe::egui;
use egui::emath::RectTransform;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub type Loaded = Result<(RunData, Option<VideoDecoder>), String>;

/// Loads a run and opens its video's decoder (a job thread).
pub fn load_job(dir: PathBuf, ctx: &egui::Context) -> Job<Loaded> {
    let c = ctx.clone();
    Job::spawn("open run", ctx, move || {
        let run = load_run(&dir)?;
        let dec = match &run.video {
            Some(p) => VideoDecoder::open(p, &c).ok(),
            None => None,
        };
        Ok((run, dec))
    })
}

#[derive(Default)]
pub struct FeedbackState {
    pub run: Option<RunData>,
    pub loading: Option<Job<Loaded>>,
    pub frames: Option<FrameCache>,
    pub traces: traces::TraceState,
    /// Playing or paused, rate, direction, loop (the cursor is
    /// `traces.cursor_s`).
    pub playback: playback::Playback,
    /// The video's zoom and pan.
    pub zoom: video_view::ZoomPan,
    /// Image pixel → screen for the frame as drawn this frame (None when
    /// no frame is drawn): annotations over the video draw through it.
    pub video_transform: Option<RectTransform>,
    /// The video's box on screen (the frame is clipped to it).
    pub video_rect: Option<egui::Rect>,
    /// Another tool (drawing on the video) takes the primary drag, so it
    /// does not pan; the wheel still zooms.
    pub video_drag_taken: bool,
    /// The saved playback rate has been read into `playback`.
    pub rate_loaded: bool,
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
    /// Drawings and measurements on the video, the clip's in/out points.
    pub annotate: super::annotate::AnnotateState,
}

impl FeedbackState {
    pub fn open(&mut self, dir: PathBuf, ctx: &egui::Context) {
        self.error = None;
        self.loading = Some(load_job(dir, ctx));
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
                self.playback.pause();
                self.playback.clear_loop();
                self.zoom.reset();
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
    video_controls::run(ui, fb, &mut cx.settings.playback_speed);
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
            // The frame is sized from the panel; the tools and transport
            // under it scroll when the window is short (nothing clipped).
            let avail = ui.available_size();
            egui::ScrollArea::vertical()
                .id_salt("feedback-video-column")
                .show(ui, |ui| video(ui, &ctx, fb, avail));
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
            fb.playback.pause();
        }
    });
    if let Some((from_s, to_s)) = fb.traces.span_done.take()
        && let Some(run) = &fb.run
    {
        let dir = run.dir.clone();
        cx.send(Command::SaveMeanWindow { dir, from_s, to_s });
    }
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
            .on_hover_text("the frames from in to out (I/O keys) with the velocity drawn on")
            .clicked()
        {
            let (dir, id) = (run.dir.clone(), run.meta.run_id.clone());
            let (spec, mp4) = (fb.annotate.clip_spec(run), fb.annotate.mp4);
            fb.export = Some(Job::spawn("export video", &ctx, move || {
                export::video_clip(&dir, &id, &out, spec, mp4)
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

fn video(ui: &mut egui::Ui, ctx: &egui::Context, fb: &mut FeedbackState, avail: egui::Vec2) {
    let Some(run) = fb.run.as_ref() else { return };
    fb.video_transform = None;
    fb.video_rect = None;
    match (&mut fb.frames, fb.wanted_frame) {
        (Some(cache), Some(want)) => {
            let prefetch = if fb.playback.playing { 3 } else { 1 };
            if let Some((shown, tex)) = cache.get(ctx, want, prefetch) {
                fb.shown_frame = Some(shown);
                let px = tex.size_vec2();
                let w = avail.x.min((avail.y - 215.0).max(100.0) * px.x / px.y);
                let layer = video_view::Layer {
                    texture: tex.id(),
                    size_px: px,
                    opacity: 1.0,
                };
                let drawn = video_view::show(
                    ui,
                    &mut fb.zoom,
                    egui::vec2(w, w * px.y / px.x),
                    &[layer],
                    !fb.video_drag_taken,
                    &format!("video frame {shown}"),
                );
                fb.video_transform = drawn.as_ref().map(|d| d.transform);
                fb.video_rect = drawn.as_ref().map(|d| d.rect);
                // A drawing tool takes the left click; the zoom keeps the
                // wheel and the other buttons' drags.
                fb.video_drag_taken = fb.annotate.tool != super::annotate::Tool::Off;
                if let Some(d) = drawn {
                    let t = fb.traces.cursor_s;
                    super::annotate::show(ui, &mut fb.annotate, run, &d.response, d.transform, t);
                }
            } else {
                ui.allocate_space(egui::vec2(avail.x, avail.x * 0.75));
            }
            if fb.shown_frame != Some(want) {
                ui.ctx().request_repaint_after(Duration::from_millis(5));
            }
            let t = run.frame_t.get(want).copied().unwrap_or(0.0);
            ui.label(format!(
                "frame {} / {} at {:.3} s from the start (session {:.3} s; sync offset {:+.1} ms{})",
                want,
                cache.frames(),
                run.since_start_s(t),
                t,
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
    video_controls::transport(ui, fb, avail.x);
    let Some(run) = fb.run.as_ref() else { return };
    if let Some(v) = run.velocity_at(fb.traces.cursor_s) {
        ui.label(
            egui::RichText::new(format!(
                "{v:.2} m/s at {:.2} s · {:.2} m",
                run.since_start_s(fb.traces.cursor_s),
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
    // The figures in a narrow column, the kick table in the rest (it has
    // up to eight columns).
    ui.horizontal_top(|ui| {
        let summary_w = (ui.available_width() * 0.32).clamp(200.0, 300.0);
        ui.vertical(|ui| {
            ui.set_width(summary_w);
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
            imu_note(ui, run);
        });
        ui.separator();
        ui.vertical(|ui| {
            let res = fb
                .results
                .current()
                .map(|s| (&s.results, s.label.as_deref()));
            let table = super::kicks::table(run, res);
            if let Some(t) = super::kicks::show(ui, &table, fb.traces.cursor_s) {
                fb.traces.cursor_s = t;
                fb.playback.pause();
            }
        });
    });
}

/// Why the IMU angles start late: the calibration posture before them.
fn imu_note(ui: &mut egui::Ui, run: &RunData) {
    if let Some(until) = run.imu_angles.as_ref().and_then(|a| a.posture_until_s)
        && until > run.start_s()
    {
        ui.add(
            egui::Label::new(
                egui::RichText::new(format!(
                    "IMU angles from {:.1} s: before it the athlete stood, then lay still, for the sensors' mounting calibration (the angles there are zero by construction, so they are left out).",
                    run.since_start_s(until)
                ))
                .small(),
            )
            .wrap(),
        );
    }
}
