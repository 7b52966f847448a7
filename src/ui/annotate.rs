//! Drawing and measuring on the feedback screen's video: a tool bar (line,
//! angle, stopwatch, scale, trajectories, delete, clear), clicks placed in
//! image pixels through the image → screen transform, the drawings painted
//! over the frame, and the clip's in and out points (I and O keys). Saved
//! with the run in `annotations.json` (`run::annotations`) after each
//! change; a damaged file is shown, not overwritten, until replaced.

use super::rundata::RunData;
use crate::body::points::PointSeries;
use crate::run::annotations::{
    Annotation, Annotations, Px, ScaleRef, Shape, Span, angle_deg, trajectory,
};
use eframe::egui;
use eframe::egui::emath::RectTransform;
use egui::{Color32, Pos2, Stroke};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Tool {
    #[default]
    Off,
    Line,
    Angle,
    Stopwatch,
    Scale,
    Delete,
}

impl Tool {
    fn clicks(self) -> usize {
        match self {
            Tool::Line | Tool::Scale => 2,
            Tool::Angle => 3,
            Tool::Stopwatch | Tool::Delete => 1,
            Tool::Off => 0,
        }
    }

    fn hint(self) -> &'static str {
        match self {
            Tool::Off => "",
            Tool::Line => "line: click its two ends",
            Tool::Angle => "angle: click one end, the vertex, the other end",
            Tool::Stopwatch => "stopwatch: click where to show it; it starts at the cursor",
            Tool::Scale => "scale: click the two ends of a line of known length",
            Tool::Delete => "delete: click a drawing",
        }
    }
}

pub struct AnnotateState {
    /// The run these belong to.
    pub dir: Option<PathBuf>,
    pub ann: Annotations,
    pub tool: Tool,
    /// Points placed so far for the tool, image pixels.
    pub pending: Vec<Px>,
    /// New drawings are shown only within ±`span_s` of their time.
    pub tie_to_time: bool,
    pub span_s: f64,
    /// The scale tool's known length, metres.
    pub scale_length_m: f64,
    /// The tracked markers in pixels, when the run has them.
    pub tracks: Option<PointSeries>,
    pub tracks_note: Option<String>,
    /// The file could not be read: nothing is saved until it is replaced.
    pub blocked: bool,
    pub error: Option<String>,
    /// MP4 as well as the AVI on clip export.
    pub mp4: bool,
    /// Image pixels → screen, as last drawn.
    pub to_screen: Option<RectTransform>,
}

impl Default for AnnotateState {
    fn default() -> Self {
        Self {
            dir: None,
            ann: Annotations::default(),
            tool: Tool::Off,
            pending: Vec::new(),
            tie_to_time: false,
            span_s: 0.5,
            scale_length_m: 1.0,
            tracks: None,
            tracks_note: None,
            blocked: false,
            error: None,
            mp4: false,
            to_screen: None,
        }
    }
}

const LINE_RGB: Color32 = Color32::from_rgb(255, 60, 200);
const ANGLE_RGB: Color32 = Color32::from_rgb(80, 255, 120);
const SCALE_RGB: Color32 = Color32::from_rgb(255, 255, 255);
const TRACK_RGB: Color32 = Color32::from_rgb(255, 170, 0);

impl AnnotateState {
    /// Loads the run's annotations and marker tracks when the run changes.
    pub fn sync(&mut self, run: &RunData) {
        if self.dir.as_ref() == Some(&run.dir) {
            return;
        }
        *self = Self {
            dir: Some(run.dir.clone()),
            mp4: self.mp4,
            ..Self::default()
        };
        match Annotations::read(&run.dir) {
            Ok(a) => self.ann = a,
            Err(e) => {
                self.error = Some(format!("annotations not loaded: {e}"));
                self.blocked = true;
            }
        }
        match crate::run::annotations::marker_tracks(&run.dir) {
            Ok(Some(t)) => self.tracks = Some(t),
            Ok(None) => {
                self.tracks_note = Some("no tracked markers yet (solve or digitise the run)".into())
            }
            Err(e) => self.tracks_note = Some(format!("markers not loaded: {e}")),
        }
    }

    fn save(&mut self) {
        if self.blocked {
            return;
        }
        if let Some(d) = &self.dir {
            self.error = self
                .ann
                .write(d)
                .err()
                .map(|e| format!("annotations not saved: {e}"));
        }
    }

    /// Places one point of the current tool (image pixels) at time
    /// `t_s` from the run's start; completes a drawing once it has its
    /// points.
    pub fn click(&mut self, p: Px, t_s: f64) {
        match self.tool {
            Tool::Off => return,
            Tool::Delete => {
                if let Some(i) = self.nearest(p, t_s, 15.0) {
                    self.ann.items.remove(i);
                    self.save();
                }
                return;
            }
            _ => {}
        }
        self.pending.push(p);
        if self.pending.len() < self.tool.clicks() {
            return;
        }
        let pts = std::mem::take(&mut self.pending);
        let span = self.tie_to_time.then_some(Span {
            from_s: t_s - self.span_s,
            to_s: t_s + self.span_s,
        });
        let shape = match self.tool {
            Tool::Line => Shape::Line {
                a: pts[0],
                b: pts[1],
            },
            Tool::Angle => Shape::Angle {
                a: pts[0],
                vertex: pts[1],
                b: pts[2],
            },
            Tool::Stopwatch => Shape::Stopwatch {
                at: pts[0],
                start_s: t_s,
                stop_s: None,
            },
            Tool::Scale => {
                self.ann.scale = Some(ScaleRef {
                    a: pts[0],
                    b: pts[1],
                    length_m: self.scale_length_m,
                });
                self.save();
                return;
            }
            Tool::Off | Tool::Delete => return,
        };
        self.ann.items.push(Annotation { shape, span });
        self.save();
    }

    /// Stops the running stopwatches at `t_s`.
    pub fn stop_stopwatches(&mut self, t_s: f64) {
        let mut any = false;
        for it in &mut self.ann.items {
            if let Shape::Stopwatch {
                start_s,
                stop_s: stop @ None,
                ..
            } = &mut it.shape
            {
                *stop = Some(t_s.max(*start_s));
                any = true;
            }
        }
        if any {
            self.save();
        }
    }

    pub fn set_in(&mut self, t_s: f64) {
        self.ann.in_s = Some(t_s);
        if self.ann.out_s.is_some_and(|o| o <= t_s) {
            self.ann.out_s = None;
        }
        self.save();
    }

    pub fn set_out(&mut self, t_s: f64) {
        self.ann.out_s = Some(t_s);
        if self.ann.in_s.is_some_and(|i| i >= t_s) {
            self.ann.in_s = None;
        }
        self.save();
    }

    /// The clip to export: in → out, or the whole video (times from the
    /// run's start; the first frames can precede it by the sync offset).
    pub fn clip_spec(&self, run: &RunData) -> crate::video::clip::ClipSpec {
        let (a, b) = run.t_range();
        let whole = match (run.frame_t.first(), run.frame_t.last()) {
            (Some(&f), Some(&l)) => (run.since_start_s(f.min(a)), run.since_start_s(l.max(b))),
            _ => (0.0, b - a),
        };
        let (i, o) = self.ann.in_out().unwrap_or(whole);
        crate::video::clip::ClipSpec::new(i, o)
    }

    /// The visible drawing nearest `p` within `max_px` image pixels.
    fn nearest(&self, p: Px, t_s: f64, max_px: f64) -> Option<usize> {
        let seg = |a: Px, b: Px| -> f64 {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l2 = dx * dx + dy * dy;
            let f = if l2 > 0.0 {
                (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p[0] - a[0] - f * dx).hypot(p[1] - a[1] - f * dy)
        };
        self.ann
            .items
            .iter()
            .enumerate()
            .filter(|(_, it)| it.visible_at(t_s))
            .map(|(i, it)| {
                let d = match it.shape {
                    Shape::Line { a, b } => seg(a, b),
                    Shape::Angle { a, vertex, b } => seg(a, vertex).min(seg(vertex, b)),
                    Shape::Stopwatch { at, .. } => (p[0] - at[0]).hypot(p[1] - at[1]),
                };
                (i, d)
            })
            .filter(|(_, d)| *d <= max_px)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }
}

fn keys(ui: &egui::Ui, st: &mut AnnotateState, t_s: f64) {
    if ui.ctx().egui_wants_keyboard_input() {
        return;
    }
    let (i, o, esc) = ui.input(|x| {
        (
            x.key_pressed(egui::Key::I),
            x.key_pressed(egui::Key::O),
            x.key_pressed(egui::Key::Escape),
        )
    });
    if i {
        st.set_in(t_s);
    }
    if o {
        st.set_out(t_s);
    }
    if esc {
        st.pending.clear();
        st.tool = Tool::Off;
    }
}

/// The tool bar and the drawings over the frame. `image` is the frame's
/// response, `to_screen` maps image pixels onto the screen, `cursor_s` is
/// the cursor on the session clock.
pub fn show(
    ui: &mut egui::Ui,
    st: &mut AnnotateState,
    run: &RunData,
    image: &egui::Response,
    to_screen: RectTransform,
    cursor_s: f64,
) {
    st.sync(run);
    st.to_screen = Some(to_screen);
    let t = run.since_start_s(cursor_s);
    keys(ui, st, t);
    // Clicks only while a tool is on: otherwise the frame's own gestures
    // (zoom, pan) have it.
    if st.tool != Tool::Off {
        let r = ui.interact(image.rect, image.id.with("annotate"), egui::Sense::click());
        if r.clicked()
            && let Some(pos) = r.interact_pointer_pos()
        {
            let p = to_screen.inverse().transform_pos(pos);
            st.click([p.x as f64, p.y as f64], t);
        }
    }
    paint(ui, st, run, image.rect, to_screen, cursor_s, t);
    tool_bar(ui, st, t);
    measurements(ui, st, run, t);
}

fn to_pos(p: Px) -> Pos2 {
    Pos2::new(p[0] as f32, p[1] as f32)
}

fn label(painter: &egui::Painter, at: Pos2, text: String, colour: Color32) {
    let font = egui::FontId::proportional(14.0);
    let galley = painter.layout_no_wrap(text, font, colour);
    let r = egui::Rect::from_min_size(at + egui::vec2(6.0, -20.0), galley.size()).expand(2.0);
    painter.rect_filled(r, 2.0, Color32::from_black_alpha(170));
    painter.galley(r.min + egui::vec2(2.0, 2.0), galley, colour);
}

fn paint(
    ui: &egui::Ui,
    st: &AnnotateState,
    run: &RunData,
    rect: egui::Rect,
    to_screen: RectTransform,
    cursor_s: f64,
    t: f64,
) {
    let painter = ui.painter_at(rect);
    let s = |p: Px| to_screen.transform_pos(to_pos(p));
    let scale = st
        .ann
        .px_per_m(run.results.as_ref().and_then(|r| r.px_per_m));
    if st.ann.trajectories.shown
        && let Some(tr) = &st.tracks
    {
        let w = st.ann.trajectories.window_frames;
        for l in crate::body::MARKED {
            for piece in trajectory(tr, l.index(), cursor_s, w) {
                let pts: Vec<Pos2> = piece.iter().map(|&p| s(p)).collect();
                painter.add(egui::Shape::line(pts, Stroke::new(1.5, TRACK_RGB)));
            }
            // The marker now.
            if let Some(now) = trajectory(tr, l.index(), cursor_s, 0).first()
                && let Some(&p) = now.first()
            {
                painter.circle_filled(s(p), 3.0, TRACK_RGB);
            }
        }
    }
    if let Some(sc) = &st.ann.scale {
        let (a, b) = (s(sc.a), s(sc.b));
        painter.line_segment([a, b], Stroke::new(1.5, SCALE_RGB));
        painter.circle_stroke(a, 3.0, Stroke::new(1.0, SCALE_RGB));
        painter.circle_stroke(b, 3.0, Stroke::new(1.0, SCALE_RGB));
        label(&painter, b, format!("scale {} m", sc.length_m), SCALE_RGB);
    }
    for it in st.ann.items.iter().filter(|it| it.visible_at(t)) {
        let text = it.measure_text(t, scale);
        match it.shape {
            Shape::Line { a, b } => {
                let (a, b) = (s(a), s(b));
                painter.line_segment([a, b], Stroke::new(2.0, LINE_RGB));
                painter.circle_filled(a, 3.0, LINE_RGB);
                painter.circle_filled(b, 3.0, LINE_RGB);
                label(&painter, a.lerp(b, 0.5), text, LINE_RGB);
            }
            Shape::Angle { a, vertex, b } => {
                let (pa, pv, pb) = (s(a), s(vertex), s(b));
                painter.line_segment([pv, pa], Stroke::new(2.0, ANGLE_RGB));
                painter.line_segment([pv, pb], Stroke::new(2.0, ANGLE_RGB));
                // The arc between the arms, a third of the shorter arm.
                let r = (pa - pv).length().min((pb - pv).length()) / 3.0;
                let (t0, mut t1) = ((pa - pv).angle(), (pb - pv).angle());
                if angle_deg(a, vertex, b).is_some() && r > 1.0 {
                    let tau = std::f32::consts::TAU;
                    while t1 - t0 > std::f32::consts::PI {
                        t1 -= tau;
                    }
                    while t0 - t1 > std::f32::consts::PI {
                        t1 += tau;
                    }
                    let arc: Vec<Pos2> = (0..=16)
                        .map(|k| {
                            let th = t0 + (t1 - t0) * k as f32 / 16.0;
                            pv + r * egui::vec2(th.cos(), th.sin())
                        })
                        .collect();
                    painter.add(egui::Shape::line(arc, Stroke::new(1.5, ANGLE_RGB)));
                }
                label(&painter, pv, text, ANGLE_RGB);
            }
            Shape::Stopwatch { at, stop_s, .. } => {
                let p = s(at);
                let c = if stop_s.is_some() {
                    Color32::WHITE
                } else {
                    Color32::YELLOW
                };
                painter.circle_stroke(p, 5.0, Stroke::new(1.5, c));
                label(&painter, p, text, c);
            }
        }
    }
    // The points placed so far, and the next segment to the pointer.
    let colour = Color32::from_rgb(255, 255, 0);
    let hover = ui
        .ctx()
        .pointer_hover_pos()
        .filter(|p| rect.contains(*p) && st.tool != Tool::Off);
    let pts: Vec<Pos2> = st.pending.iter().map(|&p| s(p)).chain(hover).collect();
    for w in pts.windows(2) {
        painter.line_segment([w[0], w[1]], Stroke::new(1.0, colour));
    }
    for p in st.pending.iter().map(|&p| s(p)) {
        painter.circle_filled(p, 3.0, colour);
    }
}

/// The visible drawings' measurements as text (readable beside the frame,
/// and by a screen reader).
fn measurements(ui: &mut egui::Ui, st: &AnnotateState, run: &RunData, t: f64) {
    let solve = run.results.as_ref().and_then(|r| r.px_per_m);
    let scale = st.ann.px_per_m(solve);
    ui.horizontal_wrapped(|ui| {
        match (st.ann.scale.and_then(|s| s.px_per_m()), solve) {
            (Some(s), _) => ui.weak(format!("scale {s:.1} px/m (reference line)")),
            (None, Some(s)) => ui.weak(format!("scale {s:.1} px/m (the solve's)")),
            (None, None) => ui.weak("no scale: lengths in pixels (set one with Scale)"),
        };
        for (i, it) in st.ann.items.iter().enumerate() {
            if !it.visible_at(t) {
                continue;
            }
            let kind = match it.shape {
                Shape::Line { .. } => "line",
                Shape::Angle { .. } => "angle",
                Shape::Stopwatch { .. } => "stopwatch",
            };
            ui.label(format!("{kind} {}: {}", i + 1, it.measure_text(t, scale)));
        }
    });
}

fn tool_bar(ui: &mut egui::Ui, st: &mut AnnotateState, t: f64) {
    ui.horizontal_wrapped(|ui| {
        let before = st.tool;
        for (tool, name, tip) in [
            (Tool::Line, "Line", "a line and its length"),
            (Tool::Angle, "Angle", "an angle from three points"),
            (
                Tool::Stopwatch,
                "Stopwatch",
                "a stopwatch from the cursor's time",
            ),
            (
                Tool::Scale,
                "Scale",
                "a line of known length sets metres per pixel",
            ),
            (Tool::Delete, "Delete", "click a drawing to remove it"),
        ] {
            if ui
                .selectable_label(st.tool == tool, name)
                .on_hover_text(tip)
                .clicked()
            {
                st.tool = if st.tool == tool { Tool::Off } else { tool };
            }
        }
        if st.tool != before {
            st.pending.clear();
        }
        let mut shown = st.ann.trajectories.shown;
        if ui
            .toggle_value(&mut shown, "Trajectories")
            .on_hover_text("the tracked markers' paths around the frame")
            .changed()
        {
            st.ann.trajectories.shown = shown;
            st.save();
        }
        if ui
            .add_enabled(!st.ann.items.is_empty(), egui::Button::new("Clear"))
            .on_hover_text("remove every drawing (the scale and in/out stay)")
            .clicked()
        {
            st.ann.items.clear();
            st.pending.clear();
            st.save();
        }
    });
    ui.horizontal_wrapped(|ui| {
        match st.tool {
            Tool::Scale => {
                ui.label("known length");
                ui.add(
                    egui::DragValue::new(&mut st.scale_length_m)
                        .range(0.01..=50.0)
                        .speed(0.01)
                        .suffix(" m"),
                );
            }
            Tool::Off | Tool::Delete => {}
            _ => {
                ui.checkbox(&mut st.tie_to_time, "only around this time")
                    .on_hover_text("shown within ± the span of the cursor's time; else always");
                if st.tie_to_time {
                    ui.add(
                        egui::DragValue::new(&mut st.span_s)
                            .range(0.02..=30.0)
                            .speed(0.05)
                            .prefix("± ")
                            .suffix(" s"),
                    );
                }
            }
        }
        if st.ann.trajectories.shown {
            let mut w = st.ann.trajectories.window_frames;
            if ui
                .add(
                    egui::DragValue::new(&mut w)
                        .range(1..=500)
                        .prefix("± ")
                        .suffix(" frames"),
                )
                .changed()
            {
                st.ann.trajectories.window_frames = w;
                st.save();
            }
            if let Some(n) = &st.tracks_note {
                ui.weak(n);
            }
        }
        let running = st
            .ann
            .items
            .iter()
            .any(|i| matches!(i.shape, Shape::Stopwatch { stop_s: None, .. }));
        if running
            && ui
                .button("Stop stopwatch")
                .on_hover_text("stops it at the cursor's time")
                .clicked()
        {
            st.stop_stopwatches(t);
        }
        if st.tool != Tool::Off {
            ui.weak(st.tool.hint());
        }
    });
    ui.horizontal_wrapped(|ui| {
        if ui
            .button("In (I)")
            .on_hover_text("the clip starts at the cursor")
            .clicked()
        {
            st.set_in(t);
        }
        if ui
            .button("Out (O)")
            .on_hover_text("the clip ends at the cursor")
            .clicked()
        {
            st.set_out(t);
        }
        let f = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.2} s"));
        match st.ann.in_out() {
            Some((a, b)) => ui.label(format!("clip {a:.2}–{b:.2} s ({:.2} s)", b - a)),
            None => ui.label(format!(
                "clip in {} · out {} (whole run until both are set)",
                f(st.ann.in_s),
                f(st.ann.out_s)
            )),
        };
        if (st.ann.in_s.is_some() || st.ann.out_s.is_some()) && ui.button("Clear in/out").clicked()
        {
            st.ann.in_s = None;
            st.ann.out_s = None;
            st.save();
        }
        ui.checkbox(&mut st.mp4, "MP4 too")
            .on_hover_text("“Export video clip” also writes an H.264 MP4 through ffmpeg");
    });
    if let Some(e) = &st.error {
        ui.colored_label(Color32::RED, e);
        if st.blocked
            && ui
                .button("Replace the damaged annotations file")
                .on_hover_text("saves the drawings made since over the damaged file")
                .clicked()
        {
            st.blocked = false;
            st.save();
        }
    }
}
