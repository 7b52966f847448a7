//! The video's transport on the feedback screen's state (the compare
//! screen drives the same): the keys Kinovea and editing-program users
//! expect, the buttons, the rate chooser (0.1×–2×), the loop over a kick
//! or the mean window, and the scrub bar. The state machine itself is
//! `playback.rs`.

use super::feedback::FeedbackState;
use super::playback::{self, Direction, LoopOn, RATES};
use eframe::egui;
use egui::Key;

/// The keys, as the help tooltip shows them.
pub const KEYS_HELP: &str = "\
J / K / L: play backwards / pause / play forwards (J or L again: faster)
K held + J / L: one frame back / forwards
space: play / pause
left / right arrow: one frame
shift + left / right: one second
ctrl + left / right: previous / next kick start
Home / End: start / end of the run
On the video: the wheel (or a pinch) zooms about the pointer, a drag pans,
a double-click fits the frame again.";

#[derive(Default)]
struct Pressed {
    j: bool,
    k: bool,
    l: bool,
    k_held: bool,
    space: bool,
    left: bool,
    right: bool,
    shift: bool,
    command: bool,
    home: bool,
    end: bool,
}

/// The transport keys (nothing while a text field has the keyboard).
pub fn keys(ui: &egui::Ui, fb: &mut FeedbackState) {
    if ui.ctx().egui_wants_keyboard_input() {
        return;
    }
    let k = ui.input(|i| Pressed {
        j: i.key_pressed(Key::J),
        k: i.key_pressed(Key::K),
        l: i.key_pressed(Key::L),
        k_held: i.key_down(Key::K),
        space: i.key_pressed(Key::Space),
        left: i.key_pressed(Key::ArrowLeft),
        right: i.key_pressed(Key::ArrowRight),
        shift: i.modifiers.shift,
        command: i.modifiers.command,
        home: i.key_pressed(Key::Home),
        end: i.key_pressed(Key::End),
    });
    if k.space {
        fb.playback.toggle();
    }
    if k.k {
        fb.playback.pause();
    }
    if k.k_held && (k.j || k.l) {
        // As in the editing programs: K held makes J/L single steps.
        fb.playback.pause();
        fb.step_frames(if k.l { 1 } else { -1 });
    } else {
        if k.j {
            fb.playback.reverse();
        }
        if k.l {
            fb.playback.forward();
        }
    }
    if k.left || k.right {
        fb.playback.pause();
        let forward = k.right;
        if k.shift {
            fb.traces.cursor_s += if forward { 1.0 } else { -1.0 };
            clamp_cursor(fb);
        } else if k.command {
            step_kick(fb, forward);
        } else {
            fb.step_frames(if forward { 1 } else { -1 });
        }
    }
    if let Some(run) = &fb.run {
        let (a, b) = run.t_range();
        if k.home {
            fb.traces.cursor_s = a;
        }
        if k.end {
            fb.traces.cursor_s = b;
        }
    }
}

fn clamp_cursor(fb: &mut FeedbackState) {
    if let Some(run) = &fb.run {
        let (a, b) = run.t_range();
        fb.traces.cursor_s = fb.traces.cursor_s.clamp(a, b);
    }
}

/// To the next (or previous) kick's start.
pub fn step_kick(fb: &mut FeedbackState, forward: bool) {
    let Some(run) = &fb.run else { return };
    let starts: Vec<f64> = run.kicks.iter().map(|k| k.start_s).collect();
    if let Some(t) = playback::next_kick_start(&starts, fb.traces.cursor_s, forward) {
        fb.traces.cursor_s = t;
    }
}

/// Follows the looped kick or mean window if it moved (a new kick list, a
/// new window), or drops the loop when it is gone.
fn refresh_loop(fb: &mut FeedbackState) {
    let span = match (fb.playback.loop_on, &fb.run) {
        (Some(LoopOn::Kick(i)), Some(run)) => run.kicks.get(i).map(|k| (k.start_s, k.end_s)),
        (Some(LoopOn::MeanWindow), _) => fb.traces.span,
        _ => None,
    };
    match (fb.playback.loop_on, span) {
        (Some(on), Some((a, b))) if fb.playback.loop_span() != Some((a, b)) => {
            fb.playback.set_loop(on, a, b)
        }
        (Some(_), None) => fb.playback.clear_loop(),
        _ => {}
    }
}

/// This frame's keys and playback; `saved_rate` is the settings' rate
/// (read when the screen first shows, written back after).
pub fn run(ui: &egui::Ui, fb: &mut FeedbackState, saved_rate: &mut f64) {
    if !fb.rate_loaded {
        fb.playback.set_rate(*saved_rate);
        fb.rate_loaded = true;
    }
    keys(ui, fb);
    play(ui, fb);
    *saved_rate = fb.playback.rate();
}

/// Moves the cursor while playing (real time × rate, 0.1 s at most a
/// frame so a stall does not jump).
pub fn play(ui: &egui::Ui, fb: &mut FeedbackState) {
    refresh_loop(fb);
    if !fb.playback.playing {
        return;
    }
    let Some(range) = fb.run.as_ref().map(|r| r.t_range()) else {
        return;
    };
    let dt = ui.input(|i| i.stable_dt).min(0.1) as f64;
    fb.traces.cursor_s = fb.playback.advance(fb.traces.cursor_s, dt, range);
    ui.ctx().request_repaint();
}

/// Loops the kick under the cursor.
pub fn loop_kick(fb: &mut FeedbackState) {
    let Some(run) = &fb.run else { return };
    let spans: Vec<(f64, f64)> = run.kicks.iter().map(|k| (k.start_s, k.end_s)).collect();
    if let Some(i) = playback::kick_at(&spans, fb.traces.cursor_s) {
        fb.playback
            .set_loop(LoopOn::Kick(i), spans[i].0, spans[i].1);
    }
}

/// The buttons, rate, loop and scrub bar, `width` wide.
pub fn transport(ui: &mut egui::Ui, fb: &mut FeedbackState, width: f32) {
    let Some(start) = fb.run.as_ref().map(|r| r.t_range().0) else {
        return;
    };
    ui.horizontal_wrapped(|ui| {
        if ui.button("|<").on_hover_text("start (Home)").clicked() {
            fb.traces.cursor_s = start;
        }
        if ui
            .button("< frame")
            .on_hover_text("previous frame (left arrow)")
            .clicked()
        {
            fb.playback.pause();
            fb.step_frames(-1);
        }
        let reversing = fb.playback.playing && fb.playback.direction == Direction::Reverse;
        if ui
            .selectable_label(reversing, "Reverse")
            .on_hover_text("play backwards (J; J again: faster)")
            .clicked()
        {
            fb.playback.reverse();
        }
        let label = if fb.playback.playing { "Pause" } else { "Play" };
        if ui.button(label).on_hover_text("space, K pauses").clicked() {
            fb.playback.toggle();
        }
        if ui
            .button("frame >")
            .on_hover_text("next frame (right arrow)")
            .clicked()
        {
            fb.playback.pause();
            fb.step_frames(1);
        }
        let mut rate = fb.playback.rate();
        egui::ComboBox::new("speed", "")
            .selected_text(format!("×{rate}"))
            .width(60.0)
            .show_ui(ui, |ui| {
                for v in RATES {
                    ui.selectable_value(&mut rate, v, format!("×{v}"));
                }
            })
            .response
            .on_hover_text("playback speed");
        ui.spacing_mut().slider_width = 70.0;
        ui.add(
            egui::Slider::new(&mut rate, playback::MIN_RATE..=playback::MAX_RATE)
                .logarithmic(true)
                .max_decimals(2)
                .prefix("×")
                .text("speed"),
        );
        fb.playback.set_rate(rate);
        ui.label("Keys (?)").on_hover_text(KEYS_HELP);
    });
    ui.horizontal_wrapped(|ui| {
        let on = fb.playback.loop_on;
        let kick_looped = matches!(on, Some(LoopOn::Kick(_)));
        let has_kicks = fb.run.as_ref().is_some_and(|r| !r.kicks.is_empty());
        if ui
            .add_enabled(
                has_kicks,
                egui::Button::selectable(kick_looped, "Loop kick"),
            )
            .on_hover_text("loop the kick under the cursor while playing")
            .clicked()
        {
            if kick_looped {
                fb.playback.clear_loop();
            } else {
                loop_kick(fb);
            }
        }
        let window_looped = on == Some(LoopOn::MeanWindow);
        if ui
            .add_enabled(
                fb.traces.span.is_some(),
                egui::Button::selectable(window_looped, "Loop window"),
            )
            .on_hover_text("loop the mean window while playing")
            .clicked()
        {
            match (window_looped, fb.traces.span) {
                (false, Some((a, b))) => fb.playback.set_loop(LoopOn::MeanWindow, a, b),
                _ => fb.playback.clear_loop(),
            }
        }
        if let (Some(on), Some((a, b)), Some(run)) =
            (fb.playback.loop_on, fb.playback.loop_span(), &fb.run)
        {
            let what = match on {
                LoopOn::Kick(i) => format!("kick {}", i + 1),
                LoopOn::MeanWindow => "mean window".into(),
            };
            ui.label(format!(
                "looping {what}: {:.2}–{:.2} s",
                run.since_start_s(a),
                run.since_start_s(b)
            ));
        }
        if !fb.zoom.is_fitted() && ui.button("Fit video").clicked() {
            fb.zoom.reset();
        }
    });
    let Some(run) = fb.run.as_ref() else { return };
    // On time from the run's start, like every other time shown.
    let (a, b) = run.t_range();
    let mut c = run.since_start_s(fb.traces.cursor_s);
    ui.spacing_mut().slider_width = (width - 180.0).max(80.0);
    if ui
        .add(
            egui::Slider::new(&mut c, 0.0..=(b - a))
                .suffix(" s")
                .text("scrub"),
        )
        .changed()
    {
        fb.traces.cursor_s = a + c;
        fb.playback.pause();
    }
}
