//! The video frame as drawn: fitted to its box, zoomed about the pointer
//! (mouse wheel, pinch or ctrl+wheel), panned by dragging, back to fit on
//! a double-click. `ZoomPan` is the pure part (tested); `show` draws one
//! or more frames (superimposed with an opacity each) and returns the
//! image-pixel → screen transform of the frame as drawn, which the
//! annotations over the video use.

use eframe::egui;
use egui::emath::RectTransform;
use egui::{Pos2, Rect, Vec2};

pub const MAX_ZOOM: f32 = 16.0;

/// How far the frame is zoomed and panned in its box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoomPan {
    /// 1 = the whole frame fitted to the box.
    pub zoom: f32,
    /// The frame's centre from the box's centre, points.
    pub pan: Vec2,
}

impl Default for ZoomPan {
    fn default() -> Self {
        Self {
            zoom: 1.0,
            pan: Vec2::ZERO,
        }
    }
}

/// The largest rect of the image's aspect centred in `viewport`.
pub fn fit(viewport: Rect, image_px: Vec2) -> Rect {
    if image_px.x <= 0.0 || image_px.y <= 0.0 {
        return viewport;
    }
    let s = (viewport.width() / image_px.x).min(viewport.height() / image_px.y);
    Rect::from_center_size(viewport.center(), image_px * s)
}

impl ZoomPan {
    pub fn is_fitted(&self) -> bool {
        *self == Self::default()
    }

    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Where the image is drawn (it may extend past the box; the drawing
    /// clips to the box).
    pub fn image_rect(&self, viewport: Rect, image_px: Vec2) -> Rect {
        let f = fit(viewport, image_px);
        Rect::from_center_size(viewport.center() + self.pan, f.size() * self.zoom)
    }

    /// Image pixel (0,0 top left .. width,height) → screen.
    pub fn transform(&self, viewport: Rect, image_px: Vec2) -> RectTransform {
        RectTransform::from_to(
            Rect::from_min_size(Pos2::ZERO, image_px),
            self.image_rect(viewport, image_px),
        )
    }

    /// Zooms by `factor` keeping the image point under `pointer` there.
    pub fn zoom_about(&mut self, viewport: Rect, image_px: Vec2, pointer: Pos2, factor: f32) {
        if !factor.is_finite() || factor <= 0.0 {
            return;
        }
        let z = (self.zoom * factor).clamp(1.0, MAX_ZOOM);
        let k = z / self.zoom;
        let centre = viewport.center() + self.pan;
        let new_centre = pointer + (centre - pointer) * k;
        self.zoom = z;
        self.pan = new_centre - viewport.center();
        self.clamp(viewport, image_px);
    }

    pub fn pan_by(&mut self, viewport: Rect, image_px: Vec2, delta: Vec2) {
        self.pan += delta;
        self.clamp(viewport, image_px);
    }

    /// Keeps the box covered by the image where it is larger than the box
    /// (no panning the frame out of sight).
    fn clamp(&mut self, viewport: Rect, image_px: Vec2) {
        let size = fit(viewport, image_px).size() * self.zoom;
        let room = ((size - viewport.size()) * 0.5).max(Vec2::ZERO);
        self.pan = self.pan.clamp(-room, room);
    }
}

/// One frame to draw: its texture, its size in pixels and its opacity.
#[derive(Debug, Clone, Copy)]
pub struct Layer {
    pub texture: egui::TextureId,
    pub size_px: Vec2,
    pub opacity: f32,
}

/// The frame as drawn.
pub struct Drawn {
    /// The video box (the frames are clipped to it).
    pub rect: Rect,
    /// Image pixel → screen, for the first layer's frame.
    pub transform: RectTransform,
    /// The box's response (clicks, drags, hover).
    pub response: egui::Response,
}

/// Draws `layers` in a box of `size`, each fitted with the same zoom and
/// pan, later ones over earlier ones, and handles the zoom and pan input
/// (the primary drag pans only when `drag_pans`; the secondary or middle
/// drag always does). None when there is no layer. `label` names the
/// image for accessibility (the tests find the frames by it).
pub fn show(
    ui: &mut egui::Ui,
    zp: &mut ZoomPan,
    size: Vec2,
    layers: &[Layer],
    drag_pans: bool,
    label: &str,
) -> Option<Drawn> {
    let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
    resp.widget_info(|| egui::WidgetInfo::labeled(egui::accesskit::Role::Image, true, label));
    let first = layers.first()?;
    let px = first.size_px;
    let panning = (drag_pans && resp.dragged_by(egui::PointerButton::Primary))
        || resp.dragged_by(egui::PointerButton::Secondary)
        || resp.dragged_by(egui::PointerButton::Middle);
    if resp.double_clicked() {
        zp.reset();
    } else if panning {
        zp.pan_by(rect, px, resp.drag_delta());
    }
    // The pointer over the box, even when a widget drawn over the frame
    // (an annotation tool) has the hover: the wheel still zooms.
    let over = ui.rect_contains_pointer(rect);
    if over && let Some(p) = ui.input(|i| i.pointer.hover_pos()) {
        let (scroll, pinch) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
        // A wheel notch (~50 pt) zooms by ~1.2×.
        let factor = pinch * (scroll * 0.004).exp();
        if factor != 1.0 {
            zp.zoom_about(rect, px, p, factor);
        }
    }
    if over && !zp.is_fitted() {
        ui.ctx().set_cursor_icon(egui::CursorIcon::Grab);
    }
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, egui::Color32::BLACK);
    let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
    for l in layers {
        let tint = egui::Color32::WHITE.gamma_multiply(l.opacity.clamp(0.0, 1.0));
        painter.image(l.texture, zp.image_rect(rect, l.size_px), uv, tint);
    }
    Some(Drawn {
        rect,
        transform: zp.transform(rect, px),
        response: resp,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vp() -> Rect {
        Rect::from_min_size(Pos2::new(10.0, 20.0), Vec2::new(400.0, 400.0))
    }
    const PX: Vec2 = Vec2::new(640.0, 480.0);

    #[test]
    fn fitted_frame_and_its_transform() {
        let zp = ZoomPan::default();
        let r = zp.image_rect(vp(), PX);
        assert_eq!(r.size(), Vec2::new(400.0, 300.0));
        assert_eq!(r.center(), vp().center());
        let t = zp.transform(vp(), PX);
        assert_eq!(t.transform_pos(Pos2::ZERO), r.min);
        assert_eq!(t.transform_pos(Pos2::new(640.0, 480.0)), r.max);
    }

    #[test]
    fn zoom_keeps_the_point_under_the_pointer() {
        let mut zp = ZoomPan::default();
        let p = Pos2::new(300.0, 250.0);
        let before = zp.transform(vp(), PX).inverse().transform_pos(p);
        zp.zoom_about(vp(), PX, p, 3.0);
        assert_eq!(zp.zoom, 3.0);
        let after = zp.transform(vp(), PX).inverse().transform_pos(p);
        // Float round trip through two rect maps: well under a pixel.
        assert!((before - after).length() < 1e-3, "{before:?} {after:?}");
        // Bounded: 1×..16×.
        zp.zoom_about(vp(), PX, p, 100.0);
        assert_eq!(zp.zoom, MAX_ZOOM);
        zp.zoom_about(vp(), PX, p, 1e-3);
        assert_eq!(zp.zoom, 1.0);
        // Back at fit the frame is centred again (no room to pan).
        assert_eq!(zp.pan, Vec2::ZERO);
    }

    #[test]
    fn panning_stops_at_the_frame_edge() {
        let mut zp = ZoomPan {
            zoom: 2.0,
            pan: Vec2::ZERO,
        };
        zp.pan_by(vp(), PX, Vec2::new(1000.0, -1000.0));
        // 800×600 drawn in a 400×400 box: 200 and 100 of room each way.
        assert_eq!(zp.pan, Vec2::new(200.0, -100.0));
        let r = zp.image_rect(vp(), PX);
        assert!(r.min.x <= vp().min.x && r.max.y >= vp().max.y, "{r:?}");
    }
}
