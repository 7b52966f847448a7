//! The synthetic camera's renderer: a side view from the camera buggy that
//! follows the swimmer (thesis fig. 3.3), underwater blue with pool-floor
//! tiles, the swimmer in an orange suit with black markers at the joint
//! centres (thesis fig. 6.1), and the sync LED in view.

use super::swimmer::VirtualSwimmer;
use crate::body::{Landmark, Pose};
use crate::protocol::image::RgbImage;
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Everything about how the synthetic camera sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RenderSettings {
    pub width: usize,
    pub height: usize,
    /// Metres of pool across the frame.
    pub view_width_m: f64,
    /// Draw the LED (false: as if the LED were hidden).
    pub led_visible: bool,
    /// LED centre and radius, pixels.
    pub led_px: (f64, f64, f64),
    /// Sensor noise, standard deviation in grey levels.
    pub noise_sd: f64,
    /// Motion blur: the image integrates the scene over the exposure, as a
    /// sensor does (false: the scene frozen at mid-exposure, as by a flash).
    pub motion_blur: bool,
    /// Shutter time as a fraction of the frame (or field) period; the
    /// exposure ends at the frame's end. 1: shutter open all the frame, the
    /// longest a camera can expose (a PAL camera with its shutter off).
    pub exposure_fraction: f64,
    /// Largest image motion of any landmark between consecutive
    /// sub-exposures, pixels: sub-samples are spaced this finely, so a
    /// marker's smear is continuous (its copies overlap by far more than a
    /// pixel) and the sampling ripple is a small fraction of a grey step.
    pub blur_step_px: f64,
    /// Odd and even lines exposed half a frame apart (PAL-style).
    pub interlaced: bool,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            view_width_m: 3.6,
            led_visible: true,
            led_px: (600.0, 36.0, 9.0),
            noise_sd: 0.0,
            motion_blur: false,
            exposure_fraction: 1.0,
            blur_step_px: 0.5,
            interlaced: false,
        }
    }
}

const WATER_TOP: [f32; 3] = [40.0, 120.0, 190.0];
const WATER_DEEP: [f32; 3] = [10.0, 50.0, 110.0];
const SUIT: [u8; 3] = [245, 120, 20];
const MARKER: [u8; 3] = [10, 10, 10];
const LED_OFF: [f32; 3] = [70.0, 15.0, 15.0];
const LED_ON: [f32; 3] = [255.0, 250.0, 230.0];
/// Marker radius on the suit, metres.
pub const MARKER_RADIUS_M: f64 = 0.022;

use crate::body::MARKED;

/// Where the camera looks: pool coordinates of the frame centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub centre_x_m: f64,
    pub centre_z_m: f64,
    pub px_per_m: f64,
}

impl View {
    pub fn to_px(&self, p: [f64; 2], s: &RenderSettings) -> [f64; 2] {
        [
            s.width as f64 / 2.0 + (p[0] - self.centre_x_m) * self.px_per_m,
            s.height as f64 / 2.0 - (p[1] - self.centre_z_m) * self.px_per_m,
        ]
    }

    pub fn to_pool(&self, px: [f64; 2], s: &RenderSettings) -> [f64; 2] {
        [
            self.centre_x_m + (px[0] - s.width as f64 / 2.0) / self.px_per_m,
            self.centre_z_m - (px[1] - s.height as f64 / 2.0) / self.px_per_m,
        ]
    }
}

/// The camera buggy moves at the swimmer's mean speed, so the swimmer's
/// intra-kick surge is visible against the background.
pub fn view_at(sw: &VirtualSwimmer, t_s: f64, s: &RenderSettings) -> View {
    let body_mid = 0.15 * sw.params.height_m;
    View {
        centre_x_m: sw.params.mean_velocity_m_s * t_s + body_mid,
        centre_z_m: -sw.params.depth_m,
        px_per_m: s.width as f64 / s.view_width_m,
    }
}

/// Half-thickness of the body along each segment (depth profile in the
/// sagittal view, metres per metre of stature).
fn segment_radii(h: f64) -> [(Landmark, Landmark, f64, f64); 8] {
    [
        (Landmark::ToeTip, Landmark::Ankle, 0.012 * h, 0.028 * h),
        (Landmark::Ankle, Landmark::Knee, 0.026 * h, 0.040 * h),
        (Landmark::Knee, Landmark::Hip, 0.040 * h, 0.062 * h),
        (Landmark::Hip, Landmark::Shoulder, 0.062 * h, 0.068 * h),
        (Landmark::Shoulder, Landmark::Elbow, 0.034 * h, 0.028 * h),
        (Landmark::Elbow, Landmark::Wrist, 0.028 * h, 0.020 * h),
        (Landmark::Wrist, Landmark::Fingertip, 0.020 * h, 0.010 * h),
        (
            Landmark::PelvisLower,
            Landmark::PelvisUpper,
            0.05 * h,
            0.05 * h,
        ),
    ]
}

/// A frame with everything but noise; `led_fraction` is how much of the
/// exposure the LED was lit (0 to 1).
pub fn render(
    sw: &VirtualSwimmer,
    t_s: f64,
    led_fraction: f64,
    s: &RenderSettings,
    img: &mut RgbImage,
) {
    let view = view_at(sw, t_s, s);
    background(&view, s, img);
    draw_swimmer(&sw.pose(t_s), sw.params.height_m, &view, s, img);
    if s.led_visible {
        draw_led(led_fraction, s, img);
    }
}

fn background(view: &View, s: &RenderSettings, img: &mut RgbImage) {
    let (w, h) = (s.width, s.height);
    // Floor tiles every 0.25 m with dark grout, and the black lane line;
    // grout columns depend on x only and colours on y only, so both are
    // tabulated once per frame.
    let tile_m = 0.25;
    let grout_col: Vec<bool> = (0..w)
        .map(|x| {
            let xm = view.centre_x_m + (x as f64 - w as f64 / 2.0) / view.px_per_m;
            (xm / tile_m).rem_euclid(1.0) * tile_m < 0.012
        })
        .collect();
    for y in 0..h {
        let depth_frac = y as f32 / h as f32;
        let base: [f32; 3] =
            std::array::from_fn(|c| WATER_TOP[c] + (WATER_DEEP[c] - WATER_TOP[c]) * depth_frac);
        let z = view.centre_z_m - (y as f64 - h as f64 / 2.0) / view.px_per_m;
        let lane = (z + 1.7).abs() < 0.06;
        let grout_row = ((z / tile_m).rem_euclid(1.0) * tile_m) < 0.012;
        let shade = |k: f32| -> [u8; 3] { std::array::from_fn(|c| (base[c] * k) as u8) };
        let (plain, grout, dark) = (shade(1.0), shade(0.8), shade(0.25));
        let row = &mut img.data[y * w * 3..(y + 1) * w * 3];
        for (px, &gc) in row.chunks_exact_mut(3).zip(&grout_col) {
            let c = if lane {
                dark
            } else if grout_row || gc {
                grout
            } else {
                plain
            };
            px.copy_from_slice(&c);
        }
    }
}

/// A capsule from `a` to `b` with radii tapering from `ra` to `rb` (pixels):
/// the convex hull of the two end discs.
fn capsule(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], ra: f64, rb: f64, c: [u8; 3]) {
    let (w, h) = (img.width, img.height);
    hull_spans(a, b, ra, rb, w, h, |y, x0, x1| {
        for px in img.data[(y * w + x0) * 3..(y * w + x1 + 1) * 3].chunks_exact_mut(3) {
            px.copy_from_slice(&c);
        }
    });
}

fn disk(img: &mut RgbImage, c: [f64; 2], r: f64, colour: [u8; 3]) {
    capsule(img, c, c, r, r, colour);
}

fn draw_swimmer(pose: &Pose, height_m: f64, view: &View, s: &RenderSettings, img: &mut RgbImage) {
    let px = |l: Landmark| view.to_px(pose.get(l), s);
    let k = view.px_per_m;
    for (a, b, ra, rb) in segment_radii(height_m) {
        capsule(img, px(a), px(b), ra * k, rb * k, SUIT);
    }
    for l in MARKED {
        disk(img, px(l), MARKER_RADIUS_M * k, MARKER);
    }
}

fn draw_led(fraction: f64, s: &RenderSettings, img: &mut RgbImage) {
    let f = fraction.clamp(0.0, 1.0) as f32;
    let c: [u8; 3] = std::array::from_fn(|i| (LED_OFF[i] + (LED_ON[i] - LED_OFF[i]) * f) as u8);
    let (cx, cy, r) = s.led_px;
    // A dark housing so the lit disc stands out whatever is behind it.
    disk(img, [cx, cy], r + 4.0, [20, 20, 20]);
    disk(img, [cx, cy], r, c);
}

/// The exposure of the frame (or field) whose period of `period_s` ends at
/// `end_s`: the shutter closes at the period's end and is open for
/// `exposure_fraction` of it.
pub fn exposure_window(end_s: f64, period_s: f64, s: &RenderSettings) -> (f64, f64) {
    (
        end_s - period_s * s.exposure_fraction.clamp(0.0, 1.0),
        end_s,
    )
}

/// The instant a frame's positions belong to: mid-exposure. The centroid of
/// a marker's smear is its mean position over the exposure, which differs
/// from the mid-exposure position by T²/24 times its acceleration (about
/// 0.3 px for the t1 toe at T = 1/50 s).
pub fn mid_exposure_s(end_s: f64, period_s: f64, s: &RenderSettings) -> f64 {
    let (a, b) = exposure_window(end_s, period_s, s);
    0.5 * (a + b)
}

/// Fewest sub-exposures: a pixel's share of each colour is counted in
/// steps of 1/n, so 48 keeps the time quantisation of the largest contrast
/// in the scene (marker on suit, 235 levels) under 5 grey levels, near the
/// sensor noise, even when nothing moves fast.
const MIN_SUBSAMPLES: usize = 48;

/// Per-pixel tallies for [`render_exposure`], kept between frames.
#[derive(Debug, Default)]
pub struct ExposureScratch {
    /// Sub-exposures in which the pixel saw suit / a marker.
    suit_n: Vec<u16>,
    marker_n: Vec<u16>,
    /// Background weight (1 plain, 0.8 grout, 0.25 lane line) summed over
    /// the sub-exposures in which the swimmer hid the pixel.
    hidden_bg: Vec<f32>,
    /// Marks the pixel as touched in this frame and by which layer in which
    /// sub-exposure (`base + 2k + 1` suit, `base + 2k + 2` marker), so the
    /// tallies never need clearing.
    stamp: Vec<u32>,
    base: u32,
}

/// Renders what the sensor integrates over the exposure `[a_s, b_s]`: the
/// scene sampled at sub-exposures spaced so that no landmark moves more
/// than `blur_step_px` between them (so the smear is continuous, not a
/// row of ghost copies), the background scrolling with the buggy and the
/// swimmer moving over it, averaged. Without `motion_blur`, the scene at
/// mid-exposure. `led_fraction` is the lit fraction of the exposure.
pub fn render_exposure(
    sw: &VirtualSwimmer,
    a_s: f64,
    b_s: f64,
    led_fraction: f64,
    s: &RenderSettings,
    scratch: &mut ExposureScratch,
    img: &mut RgbImage,
) {
    if !s.motion_blur || b_s <= a_s {
        render(sw, 0.5 * (a_s + b_s), led_fraction, s, img);
        return;
    }
    let (w, h) = (s.width, s.height);
    let at = |t: f64| -> [[f64; 2]; 10] {
        let v = view_at(sw, t, s);
        sw.pose(t).points.map(|p| v.to_px(p, s))
    };
    // The fastest landmark's path through the image sets the sub-sampling.
    const PROBES: usize = 16;
    let probes: Vec<[[f64; 2]; 10]> = (0..=PROBES)
        .map(|i| at(a_s + (b_s - a_s) * i as f64 / PROBES as f64))
        .collect();
    let path = (0..10)
        .map(|l| {
            probes
                .windows(2)
                .map(|p| d2(p[0][l], p[1][l]).sqrt())
                .sum::<f64>()
        })
        .fold(0.0, f64::max);
    let n = ((path / s.blur_step_px.max(0.05)).ceil() as usize + 1).clamp(MIN_SUBSAMPLES, 2048);

    let sc = scratch;
    if sc.stamp.len() != w * h {
        *sc = ExposureScratch {
            suit_n: vec![0; w * h],
            marker_n: vec![0; w * h],
            hidden_bg: vec![0.0; w * h],
            stamp: vec![0; w * h],
            base: 1,
        };
    }
    if sc.base as u64 + 2 * n as u64 + 2 >= u32::MAX as u64 {
        sc.stamp.fill(0);
        sc.base = 1;
    }
    let base = sc.base;

    // Rows: colour and the time-invariant lane line and grout rows (the
    // buggy keeps its depth); columns: grout as the floor scrolls by.
    let tile_m = 0.25;
    let grout = |m: f64| (m / tile_m).rem_euclid(1.0) * tile_m < 0.012;
    let v0 = view_at(sw, a_s, s);
    let row_kind: Vec<Option<f32>> = (0..h)
        .map(|y| {
            let z = v0.centre_z_m - (y as f64 - h as f64 / 2.0) / v0.px_per_m;
            if (z + 1.7).abs() < 0.06 {
                Some(0.25)
            } else if grout(z) {
                Some(0.8)
            } else {
                None
            }
        })
        .collect();
    let mut grout_n = vec![0u32; w];
    let mut col_k = vec![1.0f32; w];
    let radii = segment_radii(sw.params.height_m);
    for k in 0..n {
        let t = a_s + (k as f64 + 0.5) / n as f64 * (b_s - a_s);
        let view = view_at(sw, t, s);
        for (x, c) in col_k.iter_mut().enumerate() {
            let xm = view.centre_x_m + (x as f64 - w as f64 / 2.0) / view.px_per_m;
            *c = if grout(xm) {
                grout_n[x] += 1;
                0.8
            } else {
                1.0
            };
        }
        let pose = sw.pose(t);
        let px = |l: Landmark| view.to_px(pose.get(l), s);
        let pm = view.px_per_m;
        let (suit_mark, marker_mark) = (base + 2 * k as u32 + 1, base + 2 * k as u32 + 2);
        let mut cover = |y: usize, x0: usize, x1: usize, marker: bool| {
            let bg_row = row_kind[y];
            for x in x0..=x1 {
                let i = y * w + x;
                let st = sc.stamp[i];
                if st < base {
                    sc.suit_n[i] = 0;
                    sc.marker_n[i] = 0;
                    sc.hidden_bg[i] = 0.0;
                }
                let bg = bg_row.unwrap_or(col_k[x]);
                if !marker {
                    if st < suit_mark {
                        sc.stamp[i] = suit_mark;
                        sc.suit_n[i] += 1;
                        sc.hidden_bg[i] += bg;
                    }
                } else if st < marker_mark {
                    if st == suit_mark {
                        sc.suit_n[i] -= 1;
                    } else {
                        sc.hidden_bg[i] += bg;
                    }
                    sc.stamp[i] = marker_mark;
                    sc.marker_n[i] += 1;
                }
            }
        };
        for &(a, b, ra, rb) in &radii {
            hull_spans(px(a), px(b), ra * pm, rb * pm, w, h, |y, x0, x1| {
                cover(y, x0, x1, false)
            });
        }
        let r = MARKER_RADIUS_M * pm;
        for l in MARKED {
            let c = px(l);
            hull_spans(c, c, r, r, w, h, |y, x0, x1| cover(y, x0, x1, true));
        }
    }
    sc.base = base + 2 * n as u32 + 2;

    let nf = n as f32;
    let suit: [f32; 3] = SUIT.map(|v| v as f32);
    let marker: [f32; 3] = MARKER.map(|v| v as f32);
    for y in 0..h {
        let depth_frac = y as f32 / h as f32;
        let bc: [f32; 3] =
            std::array::from_fn(|c| WATER_TOP[c] + (WATER_DEEP[c] - WATER_TOP[c]) * depth_frac);
        let row = &mut img.data[y * w * 3..(y + 1) * w * 3];
        for (x, p) in row.chunks_exact_mut(3).enumerate() {
            let i = y * w + x;
            let mut bg = match row_kind[y] {
                Some(k) => k * nf,
                None => nf - 0.2 * grout_n[x] as f32,
            };
            let (mut ns, mut nm) = (0.0, 0.0);
            if sc.stamp[i] >= base {
                bg -= sc.hidden_bg[i];
                ns = sc.suit_n[i] as f32;
                nm = sc.marker_n[i] as f32;
            }
            for c in 0..3 {
                let v = (bc[c] * bg + suit[c] * ns + marker[c] * nm) / nf;
                p[c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    if s.led_visible {
        draw_led(led_fraction, s, img);
    }
}

fn d2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// The convex hull of the discs at `a` (radius `ra`) and `b` (`rb`), a
/// tapered capsule, as rows of pixel centres inside it: `f(y, x0, x1)`,
/// clipped to the image. The hull is convex, so each row is one run: the
/// span of the two discs' chords and the tangent quadrilateral's.
fn hull_spans(
    a: [f64; 2],
    b: [f64; 2],
    ra: f64,
    rb: f64,
    w: usize,
    h: usize,
    mut f: impl FnMut(usize, usize, usize),
) {
    let d = d2(a, b).sqrt();
    let quad = (d > (ra - rb).abs() + 1e-9).then(|| {
        let u = [(b[0] - a[0]) / d, (b[1] - a[1]) / d];
        let nrm = [-u[1], u[0]];
        let sn = (ra - rb) / d;
        let cs = (1.0 - sn * sn).max(0.0).sqrt();
        let dir = |sgn: f64| [sgn * cs * nrm[0] + sn * u[0], sgn * cs * nrm[1] + sn * u[1]];
        let (p, m) = (dir(1.0), dir(-1.0));
        [
            [a[0] + ra * p[0], a[1] + ra * p[1]],
            [b[0] + rb * p[0], b[1] + rb * p[1]],
            [b[0] + rb * m[0], b[1] + rb * m[1]],
            [a[0] + ra * m[0], a[1] + ra * m[1]],
        ]
    });
    let y_lo = (a[1] - ra).min(b[1] - rb);
    let y_hi = (a[1] + ra).max(b[1] + rb);
    let y0 = ((y_lo - 0.5).ceil() as i64).max(0);
    let y1 = ((y_hi - 0.5).floor() as i64).min(h as i64 - 1);
    for y in y0..=y1 {
        let yc = y as f64 + 0.5;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (c, r) in [(a, ra), (b, rb)] {
            let dy = yc - c[1];
            if dy.abs() <= r {
                let half = (r * r - dy * dy).sqrt();
                lo = lo.min(c[0] - half);
                hi = hi.max(c[0] + half);
            }
        }
        if let Some(q) = &quad {
            for e in 0..4 {
                let (p0, p1) = (q[e], q[(e + 1) % 4]);
                if (p0[1] - yc) * (p1[1] - yc) <= 0.0 && p0[1] != p1[1] {
                    let x = p0[0] + (yc - p0[1]) * (p1[0] - p0[0]) / (p1[1] - p0[1]);
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
        }
        if lo > hi {
            continue;
        }
        let x0 = ((lo - 0.5).ceil() as i64).max(0);
        let x1 = ((hi - 0.5).floor() as i64).min(w as i64 - 1);
        if x0 <= x1 {
            f(y as usize, x0 as usize, x1 as usize);
        }
    }
}

/// Gaussian sensor noise (luminance, the dominant part of a CCD's), drawn
/// from a table of normal deviates indexed by a fast generator: a normal
/// draw per byte would cost more than the render.
pub fn add_noise(img: &mut RgbImage, sd: f64, rng: &mut Rng) {
    if sd <= 0.0 {
        return;
    }
    const BITS: u32 = 14;
    const TABLE: usize = 1 << BITS;
    let table: Vec<i16> = (0..TABLE)
        .map(|_| (sd * rng.normal()).round() as i16)
        .collect();
    let mut x = rng.next_u64() | 1;
    for quad in img.data.chunks_mut(12) {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        for (k, px) in quad.chunks_exact_mut(3).enumerate() {
            let n = table[((x >> (16 * k)) as usize) & (TABLE - 1)];
            for v in px {
                *v = (*v as i16 + n).clamp(0, 255) as u8;
            }
        }
    }
}

/// Takes the even lines from `even` and the odd lines from `odd`.
pub fn interlace(even: &RgbImage, odd: &RgbImage, out: &mut RgbImage) {
    let row = out.width * 3;
    for y in 0..out.height {
        let src = if y % 2 == 0 { even } else { odd };
        out.data[y * row..(y + 1) * row].copy_from_slice(&src.data[y * row..(y + 1) * row]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::swimmer::{SwimmerParams, Technique};

    #[test]
    fn markers_are_where_the_truth_says() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let s = RenderSettings::default();
        let mut img = RgbImage::new(s.width, s.height);
        render(&sw, 1.3, 0.0, &s, &mut img);
        let view = view_at(&sw, 1.3, &s);
        let pose = sw.pose(1.3);
        for l in MARKED {
            let p = view.to_px(pose.get(l), &s);
            assert!(
                p[0] > 0.0 && p[0] < 640.0 && p[1] > 0.0 && p[1] < 480.0,
                "{l:?} out of frame at {p:?}"
            );
            let c = img.get(p[0] as usize, p[1] as usize);
            assert!(c.iter().all(|&v| v < 40), "{l:?} marker not black: {c:?}");
        }
    }

    #[test]
    fn hull_spans_fill_exactly_the_hull_of_the_two_discs() {
        let mut rng = Rng::new(5);
        for _ in 0..40 {
            let a = [rng.range(5.0, 95.0), rng.range(5.0, 75.0)];
            let b = [rng.range(5.0, 95.0), rng.range(5.0, 75.0)];
            let (ra, rb) = (rng.range(0.5, 15.0), rng.range(0.5, 15.0));
            let mut inside = vec![false; 100 * 80];
            hull_spans(a, b, ra, rb, 100, 80, |y, x0, x1| {
                for x in x0..=x1 {
                    assert!(!inside[y * 100 + x], "pixel filled twice");
                    inside[y * 100 + x] = true;
                }
            });
            // The hull is the union of the discs interpolated between the
            // two: distance to it by a fine search over the blend.
            for y in 0..80 {
                for x in 0..100 {
                    let p = [x as f64 + 0.5, y as f64 + 0.5];
                    let m = (0..=2000)
                        .map(|i| {
                            let l = i as f64 / 2000.0;
                            let c = [a[0] + l * (b[0] - a[0]), a[1] + l * (b[1] - a[1])];
                            d2(p, c).sqrt() - (ra + l * (rb - ra))
                        })
                        .fold(f64::INFINITY, f64::min);
                    if m.abs() > 0.01 {
                        assert_eq!(inside[y * 100 + x], m < 0.0, "{p:?} {a:?} {b:?} {ra} {rb}");
                    }
                }
            }
        }
    }

    /// The exposure is the time average of the instantaneous scene: the
    /// adaptive sub-sampling agrees with a brute-force average of 1000
    /// sharp renders (so the smear is continuous, not ghost copies).
    #[test]
    fn a_blurred_exposure_is_the_time_average_of_the_scene() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let s = RenderSettings {
            motion_blur: true,
            ..Default::default()
        };
        let mut worst = (0.0f64, 0.0);
        for end in [1.02, 1.13, 1.29] {
            let (a, b) = exposure_window(end, 0.02, &s);
            let mut img = RgbImage::new(s.width, s.height);
            render_exposure(
                &sw,
                a,
                b,
                0.0,
                &s,
                &mut ExposureScratch::default(),
                &mut img,
            );
            let n = 1000;
            let mut acc = vec![0.0f64; img.data.len()];
            let mut one = RgbImage::new(s.width, s.height);
            for k in 0..n {
                render(
                    &sw,
                    a + (k as f64 + 0.5) / n as f64 * (b - a),
                    0.0,
                    &s,
                    &mut one,
                );
                for (x, &v) in acc.iter_mut().zip(&one.data) {
                    *x += v as f64 / n as f64;
                }
            }
            let (mut se, mut max) = (0.0, 0.0f64);
            for (x, &v) in acc.iter().zip(&img.data) {
                let e = v as f64 - x;
                se += e * e;
                max = max.max(e.abs());
            }
            let rms = (se / acc.len() as f64).sqrt();
            worst = (worst.0.max(max), f64::max(worst.1, rms));
        }
        println!(
            "blur vs dense average: max {:.2}, rms {:.3} grey levels",
            worst.0, worst.1
        );
        // Grey levels: the sharp renders truncate where the blur rounds
        // (up to 1 everywhere, 0.5 on average), plus the 1/n quantisation
        // of coverage by sub-sampling (≤ 235/48 at a marker's edge).
        assert!(worst.0 < 8.0 && worst.1 < 1.0, "{worst:?}");
    }

    #[test]
    fn led_brightness_follows_fraction() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let s = RenderSettings::default();
        let mut img = RgbImage::new(s.width, s.height);
        let mut lvl = Vec::new();
        for f in [0.0, 0.5, 1.0] {
            render(&sw, 0.5, f, &s, &mut img);
            lvl.push(img.mean_rgb(596, 32, 8, 8)[1]);
        }
        assert!(lvl[0] < lvl[1] && lvl[1] < lvl[2], "{lvl:?}");
        let mid = (lvl[1] - lvl[0]) / (lvl[2] - lvl[0]);
        assert!((mid - 0.5).abs() < 0.02, "{mid}");
    }
}

#[cfg(test)]
mod timing {
    use super::*;
    use crate::sim::swimmer::{SwimmerParams, Technique};

    /// Figures only: `cargo test --lib render_cost -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn render_cost() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let s = RenderSettings::default();
        let mut img = RgbImage::new(s.width, s.height);
        let mut rng = Rng::new(1);
        let t0 = std::time::Instant::now();
        let n = 50;
        let mut bytes = 0;
        let (mut tr, mut tn, mut te) = (0.0, 0.0, 0.0);
        for k in 0..n {
            let a = std::time::Instant::now();
            render(&sw, k as f64 * 0.02, 0.0, &s, &mut img);
            let b = std::time::Instant::now();
            add_noise(&mut img, 2.0, &mut rng);
            let c = std::time::Instant::now();
            bytes += img.encode_jpeg(85).unwrap().len();
            te += c.elapsed().as_secs_f64();
            tn += (c - b).as_secs_f64();
            tr += (b - a).as_secs_f64();
        }
        let ms = |x: f64| x * 1e3 / n as f64;
        println!(
            "{:.2} ms per frame (render {:.2}, noise {:.2}, encode {:.2}), {} bytes per JPEG",
            ms(t0.elapsed().as_secs_f64()),
            ms(tr),
            ms(tn),
            ms(te),
            bytes / n
        );
        let blur = RenderSettings {
            motion_blur: true,
            ..s.clone()
        };
        let mut scratch = ExposureScratch::default();
        let t0 = std::time::Instant::now();
        for k in 0..n {
            let (a, b) = exposure_window(1.0 + (k + 1) as f64 * 0.02, 0.02, &blur);
            render_exposure(&sw, a, b, 0.0, &blur, &mut scratch, &mut img);
        }
        println!(
            "{:.2} ms per blurred exposure (1/50 s)",
            ms(t0.elapsed().as_secs_f64())
        );
    }
}
