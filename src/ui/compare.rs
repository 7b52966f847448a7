//! Two runs' videos compared, as in Kinovea's dual view: side by side, or
//! superimposed (run B drawn semi-transparent over run A), aligned on the
//! first LED flash, a kick's start or the runs' starts, plus a manual
//! trim. Run A is the feedback screen's run, at its cursor and under its
//! transport (keys, rate, loop), so the two videos step together: B's
//! cursor is A's plus the offset (`offset_s`, pure and tested).

use super::browser::RunEntry;
use super::feedback::{FeedbackState, Loaded, load_job};
use super::panel::PanelCtx;
use super::rundata::{FrameCache, Job, RunData, nearest_frame, poll_job};
use super::{video_controls, video_view};
use eframe::egui;
use egui::emath::RectTransform;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AlignOn {
    /// Each run's first LED flash (the LED line's first rising edge; the
    /// frames are on the LED-corrected clock, so this is the frame the
    /// flash shows in).
    #[default]
    FirstLed,
    /// The start of kick `CompareState::kick` in each run.
    KickStart,
    /// Each run's first sample.
    RunStart,
}

impl AlignOn {
    pub fn label(self) -> &'static str {
        match self {
            AlignOn::FirstLed => "first LED flash",
            AlignOn::KickStart => "kick start",
            AlignOn::RunStart => "run start",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    #[default]
    SideBySide,
    Superimposed,
}

/// The events of one run the alignment can use (session clock, seconds).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunEvents {
    pub start_s: f64,
    pub kick_starts: Vec<f64>,
    pub first_led_s: Option<f64>,
}

impl RunEvents {
    pub fn of(run: &RunData) -> Self {
        Self {
            start_s: run.start_s(),
            kick_starts: run.kicks.iter().map(|k| k.start_s).collect(),
            first_led_s: super::overlay::event_time(
                &run.sig,
                super::overlay::AlignOn::FirstLed,
                0.0,
            ),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AlignError {
    #[error("run {run} has no kick {kick} (it has {count})")]
    NoKick {
        run: char,
        kick: usize,
        count: usize,
    },
    #[error("run {0} has no LED flash")]
    NoLed(char),
}

/// The offset from A's clock to B's: B's time for A's time `t` is
/// `t + offset`, which puts the two runs' events at the same moment, plus
/// `trim_s`. `kick` is 0-based.
pub fn offset_s(
    a: &RunEvents,
    b: &RunEvents,
    on: AlignOn,
    kick: usize,
    trim_s: f64,
) -> Result<f64, AlignError> {
    let event = |e: &RunEvents, run: char| match on {
        AlignOn::FirstLed => e.first_led_s.ok_or(AlignError::NoLed(run)),
        AlignOn::KickStart => e.kick_starts.get(kick).copied().ok_or(AlignError::NoKick {
            run,
            kick: kick + 1,
            count: e.kick_starts.len(),
        }),
        AlignOn::RunStart => Ok(e.start_s),
    };
    Ok(event(b, 'B')? - event(a, 'A')? + trim_s)
}

pub struct CompareState {
    /// Run B (A is the feedback screen's run).
    pub other: Option<RunData>,
    pub frames: Option<FrameCache>,
    loading: Option<Job<Loaded>>,
    pub error: Option<String>,
    pub layout: Layout,
    pub align_on: AlignOn,
    /// The kick aligned on (0-based).
    pub kick: usize,
    /// Added to the alignment, seconds.
    pub trim_s: f64,
    /// Run B's opacity over run A when superimposed, 0..1.
    pub opacity: f32,
    /// The offset in use (B time = A time + offset); None when the
    /// alignment fails (`align_error` says why).
    pub offset_s: Option<f64>,
    pub align_error: Option<String>,
    /// Each video's zoom (superimposed uses the first).
    pub zoom: [video_view::ZoomPan; 2],
    /// The frames the cursors ask for and the frames drawn, [A, B].
    pub wanted: [Option<usize>; 2],
    pub shown: [Option<usize>; 2],
    /// Image pixel → screen of each frame as drawn, [A, B] (superimposed:
    /// both map into the same box).
    pub transforms: [Option<RectTransform>; 2],
}

impl Default for CompareState {
    fn default() -> Self {
        Self {
            other: None,
            frames: None,
            loading: None,
            error: None,
            layout: Layout::default(),
            align_on: AlignOn::default(),
            kick: 0,
            trim_s: 0.0,
            opacity: 0.5,
            offset_s: None,
            align_error: None,
            zoom: Default::default(),
            wanted: [None; 2],
            shown: [None; 2],
            transforms: [None; 2],
        }
    }
}

impl CompareState {
    /// Loads run B in the background.
    pub fn open(&mut self, dir: PathBuf, ctx: &egui::Context) {
        self.error = None;
        self.loading = Some(load_job(dir, ctx));
    }

    fn poll(&mut self) {
        match poll_job(&mut self.loading) {
            Some(Ok((run, dec))) => {
                self.frames = dec.map(FrameCache::new);
                self.other = Some(run);
                self.shown = [None; 2];
                self.zoom = Default::default();
            }
            Some(Err(e)) => self.error = Some(e),
            None => {}
        }
    }

    /// Recomputes the offset from the two runs' events.
    fn align(&mut self, a: &RunData) {
        let Some(b) = &self.other else {
            self.offset_s = None;
            return;
        };
        let r = offset_s(
            &RunEvents::of(a),
            &RunEvents::of(b),
            self.align_on,
            self.kick,
            self.trim_s,
        );
        self.align_error = r.as_ref().err().map(|e| e.to_string());
        self.offset_s = r.ok();
    }
}

/// A run chooser; returns the run picked this frame.
fn pick_run(
    ui: &mut egui::Ui,
    which: &str,
    now: Option<&Path>,
    runs: &[RunEntry],
) -> Option<PathBuf> {
    let name = |e: &RunEntry| {
        format!(
            "{} · {} · {}",
            e.meta.run_id, e.meta.athlete_id, e.meta.description
        )
    };
    let current = runs
        .iter()
        .find(|e| Some(e.dir.as_path()) == now)
        .map(name)
        .unwrap_or_else(|| "choose a run".into());
    let mut picked = None;
    egui::ComboBox::new(format!("compare-{which}"), format!("run {which}"))
        .selected_text(current)
        .width(260.0)
        .show_ui(ui, |ui| {
            for e in runs.iter().rev().filter(|e| {
                e.meta.video.is_some() || e.dir.join(crate::run::layout::VIDEO_FILE).exists()
            }) {
                if ui
                    .selectable_label(Some(e.dir.as_path()) == now, name(e))
                    .clicked()
                {
                    picked = Some(e.dir.clone());
                }
            }
        });
    picked
}

fn settings_bar(
    ui: &mut egui::Ui,
    cs: &mut CompareState,
    fb: &mut FeedbackState,
    runs: &[RunEntry],
) {
    let ctx = ui.ctx().clone();
    ui.horizontal_wrapped(|ui| {
        let a = fb.run.as_ref().map(|r| r.dir.as_path());
        if let Some(d) = pick_run(ui, "A", a, runs) {
            fb.open(d, &ctx);
        }
        let b = cs.other.as_ref().map(|r| r.dir.as_path());
        if let Some(d) = pick_run(ui, "B", b, runs) {
            cs.open(d, &ctx);
        }
        if fb.loading.is_some() || cs.loading.is_some() {
            super::busy_mark(ui);
        }
        ui.separator();
        ui.selectable_value(&mut cs.layout, Layout::SideBySide, "Side by side");
        ui.selectable_value(&mut cs.layout, Layout::Superimposed, "Superimposed");
    });
    // The opacity starts the second row: after two run names at 1280 px a
    // slider with its label no longer fits on the first (it was cut off).
    ui.horizontal_wrapped(|ui| {
        if cs.layout == Layout::Superimposed {
            ui.add(
                egui::Slider::new(&mut cs.opacity, 0.0..=1.0)
                    .text("B opacity")
                    .max_decimals(2),
            );
            ui.separator();
        }
        ui.label("Align on");
        for on in [AlignOn::FirstLed, AlignOn::KickStart, AlignOn::RunStart] {
            ui.selectable_value(&mut cs.align_on, on, on.label());
        }
        if cs.align_on == AlignOn::KickStart {
            let mut k = cs.kick + 1;
            ui.add(egui::DragValue::new(&mut k).range(1..=999).prefix("kick "));
            cs.kick = k.saturating_sub(1);
        }
        ui.label("trim");
        let mut ms = cs.trim_s * 1e3;
        ui.add(egui::DragValue::new(&mut ms).speed(1.0).suffix(" ms"))
            .on_hover_text("added to B's offset: nudge B by frames");
        cs.trim_s = ms * 1e-3;
        match (cs.offset_s, &cs.align_error) {
            (_, Some(e)) => {
                ui.colored_label(egui::Color32::RED, e);
            }
            (Some(o), None) => {
                ui.label(format!("B = A {o:+.3} s"));
            }
            _ => {}
        }
    });
}

/// The compare screen.
pub fn show(
    ui: &mut egui::Ui,
    cs: &mut CompareState,
    fb: &mut FeedbackState,
    cx: &mut PanelCtx,
    runs: &[RunEntry],
) {
    let ctx = ui.ctx().clone();
    cs.poll();
    settings_bar(ui, cs, fb, runs);
    for e in [&fb.error, &cs.error].into_iter().flatten() {
        ui.colored_label(egui::Color32::RED, e);
    }
    let Some(a) = fb.run.as_ref() else {
        ui.label("Choose run A (or open a run on the feedback screen) and run B to compare.");
        return;
    };
    cs.align(a);
    if cs.other.is_none() {
        ui.label("Choose run B to compare with.");
        return;
    }
    video_controls::run(ui, fb, &mut cx.settings.playback_speed);
    let Some(a) = fb.run.as_ref() else { return };
    let Some(b) = cs.other.as_ref() else { return };
    let cursor_a = fb.traces.cursor_s;
    let cursor_b = cursor_a + cs.offset_s.unwrap_or(0.0);
    cs.wanted = [
        nearest_frame(&a.frame_t, cursor_a),
        nearest_frame(&b.frame_t, cursor_b),
    ];
    fb.wanted_frame = cs.wanted[0];
    let prefetch = if fb.playback.playing { 3 } else { 1 };
    let mut tex = [None, None];
    for (k, cache) in [fb.frames.as_mut(), cs.frames.as_mut()]
        .into_iter()
        .enumerate()
    {
        if let (Some(c), Some(w)) = (cache, cs.wanted[k]) {
            tex[k] = c.get(&ctx, w, prefetch);
        }
    }
    cs.shown = [tex[0].as_ref().map(|t| t.0), tex[1].as_ref().map(|t| t.0)];
    fb.shown_frame = cs.shown[0];
    if cs.shown != cs.wanted {
        ctx.request_repaint_after(std::time::Duration::from_millis(5));
    }
    let layer = |k: usize, opacity: f32| {
        tex[k].as_ref().map(|(_, t)| video_view::Layer {
            texture: t.id(),
            size_px: t.size_vec2(),
            opacity,
        })
    };
    let avail = ui.available_size();
    // Room below for the labels and the transport.
    let h = (avail.y - 150.0).max(100.0);
    let aspect = |k: usize| {
        tex[k]
            .as_ref()
            .map(|(_, t)| t.size_vec2())
            .filter(|s| s.x > 0.0 && s.y > 0.0)
            .map_or(0.75, |s| s.y / s.x)
    };
    let box_of = |w: f32, k: usize| {
        let w = w.min(h / aspect(k));
        egui::vec2(w, w * aspect(k))
    };
    let label = |k: usize| match cs.shown[k] {
        Some(i) => format!("run {} frame {i}", ['A', 'B'][k]),
        None => format!("run {}: no frame", ['A', 'B'][k]),
    };
    cs.transforms = [None, None];
    match cs.layout {
        Layout::SideBySide => {
            let w = (avail.x - ui.spacing().item_spacing.x) / 2.0;
            ui.horizontal_top(|ui| {
                for k in 0..2 {
                    let layers: Vec<_> = layer(k, 1.0).into_iter().collect();
                    ui.vertical(|ui| {
                        let d = video_view::show(
                            ui,
                            &mut cs.zoom[k],
                            box_of(w, k),
                            &layers,
                            true,
                            &label(k),
                        );
                        cs.transforms[k] = d.map(|d| d.transform);
                    });
                }
            });
        }
        Layout::Superimposed => {
            let layers: Vec<_> = [layer(0, 1.0), layer(1, cs.opacity)]
                .into_iter()
                .flatten()
                .collect();
            let name = format!(
                "{} with {} over it at {:.0} %",
                label(0),
                label(1),
                cs.opacity * 100.0
            );
            let d = video_view::show(
                ui,
                &mut cs.zoom[0],
                box_of(avail.x, 0),
                &layers,
                true,
                &name,
            );
            if let Some(d) = d {
                let r = d.rect;
                cs.transforms[0] = Some(d.transform);
                cs.transforms[1] = tex[1]
                    .as_ref()
                    .map(|(_, t)| cs.zoom[0].transform(r, t.size_vec2()));
            }
        }
    }
    for (k, (run, cursor)) in [(a, cursor_a), (b, cursor_b)].into_iter().enumerate() {
        let at = cs.wanted[k].and_then(|i| run.frame_t.get(i).copied());
        let mut text = format!(
            "run {} ({}): {} at {:.3} s from its start",
            ['A', 'B'][k],
            run.meta.run_id,
            cs.wanted[k].map_or("no video".into(), |i| format!("frame {i}")),
            at.map_or(f64::NAN, |t| run.since_start_s(t)),
        );
        if !run.meta.sync.verified {
            // Its frames may sit off its data (and off the other run).
            text.push_str(" (LED sync NOT verified)");
        }
        let (f0, f1) = (run.frame_t.first(), run.frame_t.last());
        if f0.is_some_and(|&t| cursor < t) {
            text.push_str(" (before its video)");
        } else if f1.is_some_and(|&t| cursor > t) {
            text.push_str(" (after its video)");
        }
        ui.label(text);
    }
    video_controls::transport(ui, fb, avail.x);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(start: f64, kicks: &[f64], led: Option<f64>) -> RunEvents {
        RunEvents {
            start_s: start,
            kick_starts: kicks.to_vec(),
            first_led_s: led,
        }
    }

    #[test]
    fn offset_puts_the_events_together() {
        // Two runs on one session clock, minutes apart.
        let a = ev(163.0, &[164.1, 164.8, 165.5], Some(163.9));
        let b = ev(456.0, &[457.3, 458.0], Some(456.4));
        let led = offset_s(&a, &b, AlignOn::FirstLed, 0, 0.0).unwrap();
        assert!((led - (456.4 - 163.9)).abs() < 1e-9, "{led}");
        let k = offset_s(&a, &b, AlignOn::KickStart, 1, 0.0).unwrap();
        assert!((k - (458.0 - 164.8)).abs() < 1e-9, "{k}");
        // A's kick 2 start maps onto B's kick 2 start.
        assert!((164.8 + k - 458.0).abs() < 1e-9);
        let s = offset_s(&a, &b, AlignOn::RunStart, 0, 0.04).unwrap();
        assert!((s - (293.0 + 0.04)).abs() < 1e-9, "{s}");
    }

    #[test]
    fn missing_events_are_named() {
        let a = ev(0.0, &[1.0, 2.0, 3.0], None);
        let b = ev(0.0, &[1.5], Some(0.3));
        assert_eq!(
            offset_s(&a, &b, AlignOn::FirstLed, 0, 0.0),
            Err(AlignError::NoLed('A'))
        );
        let e = offset_s(&a, &b, AlignOn::KickStart, 2, 0.0).unwrap_err();
        assert_eq!(
            e,
            AlignError::NoKick {
                run: 'B',
                kick: 3,
                count: 1
            }
        );
        assert_eq!(e.to_string(), "run B has no kick 3 (it has 1)");
    }
}
