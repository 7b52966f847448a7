//! Marker tracking (thesis §8.1.1 takes the silhouette by colour
//! thresholds; this goes on to the joint markers): the swimmer's silhouette
//! and bounding box from the suit colour; the dark joint markers found by
//! unmixing each pixel into marker, suit and water colours (so a marker
//! smeared by motion blur or half over the water still weighs what it
//! covers), blobs by hysteresis flood fill with their faint flanks,
//! sub-pixel centroids. Blobs are assigned to landmarks first by body order
//! on a still frame, then frame to frame: predictions (constant
//! acceleration), fragments of a smear joined and merged markers split,
//! the pelvis triple assigned jointly as a rigid body, the rest by an
//! optimal assignment whose costs include the rigid links' lengths (read
//! off the first still frame). A lost marker is coasted on its prediction
//! at zero confidence, a leg marker kept at its segment's length from its
//! parent, a pelvis marker placed from the other two; it is re-acquired when
//! it shows again. The elbow carries no marker: it is placed on the
//! shoulder–wrist line (thesis §4.2).
//!
//! Points come out in pixels (u right, v down, pixel centres at +0.5), with a
//! confidence per point; [`LOW_CONFIDENCE`](crate::model::kinematics::LOW_CONFIDENCE)
//! flags a point for the digitiser.

use super::image::RgbImage;
use crate::model::kinematics::{N_POINTS, PointSeries, Units};
use crate::sim::swimmer::Landmark;
use serde::{Deserialize, Serialize};

// moved: issue 14 re-export
pub use crate::body::MARKED;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackerSettings {
    pub marker_rgb: [f32; 3],
    pub suit_rgb: [f32; 3],
    /// Marker fraction that seeds a blob.
    pub seed_fraction: f32,
    /// Marker fraction a blob grows into.
    pub grow_fraction: f32,
    /// Fainter pixels a blob takes at its edge (above the noise), and how
    /// many steps out.
    pub flank_fraction: f32,
    pub flank_px: usize,
    /// Search margin around the silhouette's box, pixels: the box comes
    /// from solid suit colour, which a fast foot smears below, so the margin
    /// must reach past the ankle to the toe tip (foot length plus a frame's
    /// motion: about 40 px at 640×480 for t1).
    pub roi_margin_px: usize,
    /// Largest distance from the prediction to accept a blob, pixels.
    pub gate_px: f64,
    /// Elbow along shoulder → wrist.
    pub elbow_ratio: f64,
    /// Head towards +u (None: decided from the marker layout).
    pub head_right: Option<bool>,
    /// Expected distances toe–ankle, ankle–knee, knee–hip, hip–shoulder,
    /// shoulder–wrist, wrist–finger tip in proportion (de Leva based, as the
    /// default body), for reading the body order off the first still frame.
    pub segment_ratios: [f64; 6],
}

impl Default for TrackerSettings {
    fn default() -> Self {
        Self {
            marker_rgb: [10.0, 10.0, 10.0],
            suit_rgb: [245.0, 120.0, 20.0],
            seed_fraction: 0.28,
            grow_fraction: 0.27,
            flank_fraction: 0.06,
            flank_px: 3,
            roi_margin_px: 48,
            gate_px: 45.0,
            elbow_ratio: 0.5115,
            head_right: None,
            segment_ratios: [0.118, 0.2493, 0.2425, 0.300, 0.3163, 0.108],
        }
    }
}

/// One dark blob.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Weighted centroid, pixels.
    pub centre: [f64; 2],
    /// Sum of marker fractions (≈ the marker's area in pixels).
    pub mass: f64,
    /// (u, v, weight) of its pixels.
    pub pixels: Vec<(u16, u16, f32)>,
    /// Weighted standard deviation across its long axis, pixels: a disc of
    /// radius r gives r/2, and so does its motion smear (blur stretches it
    /// along the motion only); a sliver along the suit's edge, where JPEG's
    /// halved chroma makes orange-on-blue read as dark, gives well under.
    pub minor_sd_px: f64,
}

/// Weighted centre, mass and minor-axis standard deviation of pixels.
fn blob_shape(pixels: &[(u16, u16, f32)]) -> ([f64; 2], f64, f64) {
    let (mut m, mut mu, mut mv) = (0.0f64, 0.0f64, 0.0f64);
    for &(x, y, w) in pixels {
        m += w as f64;
        mu += w as f64 * (x as f64 + 0.5);
        mv += w as f64 * (y as f64 + 0.5);
    }
    if m <= 0.0 {
        return ([f64::NAN; 2], 0.0, 0.0);
    }
    let c = [mu / m, mv / m];
    let (mut sxx, mut sxy, mut syy) = (0.0f64, 0.0f64, 0.0f64);
    for &(x, y, w) in pixels {
        let (dx, dy) = (x as f64 + 0.5 - c[0], y as f64 + 0.5 - c[1]);
        sxx += w as f64 * dx * dx;
        sxy += w as f64 * dx * dy;
        syy += w as f64 * dy * dy;
    }
    let (sxx, sxy, syy) = (sxx / m, sxy / m, syy / m);
    // Smaller eigenvalue of the 2×2 covariance; + 1/12 for the pixel's own
    // extent, so a one-pixel line is not read as zero width.
    let tr = 0.5 * (sxx + syy);
    let det = sxx * syy - sxy * sxy;
    let minor = (tr - (tr * tr - det).max(0.0).sqrt()).max(0.0) + 1.0 / 12.0;
    (c, m, minor.sqrt())
}

/// What one frame shows, before assignment.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection {
    /// Silhouette bounding box `[u0, v0, u1, v1]` (inclusive), if any suit.
    pub bbox: Option<[usize; 4]>,
    /// Suit pixels.
    pub silhouette_px: usize,
    /// Silhouette centroid.
    pub silhouette_centre: Option<[f64; 2]>,
    pub blobs: Vec<Blob>,
}

fn is_suit(p: &[u8], suit: [f32; 3]) -> bool {
    let (r, g, b) = (p[0] as f32, p[1] as f32, p[2] as f32);
    // Bright, saturated, warm: well away from blue water and dark markers.
    r > 0.55 * suit[0] && r - b > 0.45 * (suit[0] - suit[2]) && r - g > 0.3 * (suit[0] - suit[1])
}

/// Finds the silhouette and the dark blobs of one frame.
pub fn detect(img: &RgbImage, s: &TrackerSettings) -> Detection {
    detect_with_fractions(img, s).0
}

/// Marker and suit fractions of the pixels in the search region (row-major,
/// `w × h` from `(x0, y0)`), for inspection.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Fractions {
    pub x0: usize,
    pub y0: usize,
    pub w: usize,
    pub h: usize,
    pub marker: Vec<f32>,
    pub suit: Vec<f32>,
}

impl Fractions {
    pub fn at(&self, x: usize, y: usize) -> Option<(f32, f32)> {
        let (i, j) = (x.checked_sub(self.x0)?, y.checked_sub(self.y0)?);
        (i < self.w && j < self.h).then(|| (self.marker[j * self.w + i], self.suit[j * self.w + i]))
    }
}

/// [`detect`], also returning the fractions it read the blobs from.
pub fn detect_with_fractions(
    img: &RgbImage,
    s: &TrackerSettings,
) -> (Detection, Option<Fractions>) {
    let (w, h) = (img.width, img.height);
    let mut det = Detection::default();
    if w < 8 || h < 8 || img.data.len() != w * h * 3 {
        return (det, None);
    }
    // 1. Silhouette: suit-coloured pixels.
    let (mut u0, mut v0, mut u1, mut v1) = (usize::MAX, usize::MAX, 0, 0);
    let (mut n, mut su, mut sv) = (0usize, 0.0f64, 0.0f64);
    for y in 0..h {
        let row = &img.data[y * w * 3..(y + 1) * w * 3];
        let mut row_n = 0usize;
        for (x, p) in row.chunks_exact(3).enumerate() {
            if is_suit(p, s.suit_rgb) {
                row_n += 1;
                su += x as f64;
                u0 = u0.min(x);
                u1 = u1.max(x);
            }
        }
        if row_n > 0 {
            v0 = v0.min(y);
            v1 = v1.max(y);
            n += row_n;
            sv += (y * row_n) as f64;
        }
    }
    if n < 20 {
        return (det, None);
    }
    det.bbox = Some([u0, v0, u1, v1]);
    det.silhouette_px = n;
    det.silhouette_centre = Some([su / n as f64 + 0.5, sv / n as f64 + 0.5]);
    let m = s.roi_margin_px;
    let (rx0, ry0) = (u0.saturating_sub(m), v0.saturating_sub(m));
    let (rx1, ry1) = ((u1 + m).min(w - 1), (v1 + m).min(h - 1));
    let rw = rx1 - rx0 + 1;
    let rh = ry1 - ry0 + 1;

    // 2. Water colour per row, from columns outside the box.
    let mut water: Vec<Option<[f32; 3]>> = vec![None; rh];
    let mut cols: Vec<usize> = Vec::new();
    let outside_l = rx0.saturating_sub(2);
    let outside_r = (rx1 + 2).min(w);
    for k in 0..12 {
        if outside_l > 0 {
            cols.push(k * outside_l / 12);
        }
        if outside_r < w {
            cols.push(outside_r + k * (w - outside_r) / 12);
        }
    }
    let mut samples: [Vec<f32>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for (ry, wrow) in water.iter_mut().enumerate() {
        let y = ry0 + ry;
        for c in &mut samples {
            c.clear();
        }
        for &x in &cols {
            let p = img.get(x.min(w - 1), y);
            let (r, g, b) = (p[0] as f32, p[1] as f32, p[2] as f32);
            if b > r + 25.0 && b > 40.0 {
                samples[0].push(r);
                samples[1].push(g);
                samples[2].push(b);
            }
        }
        if samples[0].len() >= 3 {
            let mut med = [0.0f32; 3];
            for (c, v) in samples.iter_mut().enumerate() {
                v.sort_by(f32::total_cmp);
                med[c] = v[v.len() / 2];
            }
            *wrow = Some(med);
        }
    }
    // Rows without samples take the nearest row that has one.
    let fallback = [30.0f32, 90.0, 160.0];
    let known: Vec<usize> = (0..rh).filter(|&i| water[i].is_some()).collect();
    let water: Vec<[f32; 3]> = (0..rh)
        .map(|i| {
            water[i].unwrap_or_else(|| {
                let k = known.partition_point(|&j| j < i);
                let cand = [k.checked_sub(1).map(|j| known[j]), known.get(k).copied()];
                cand.iter()
                    .flatten()
                    .min_by_key(|&&j| j.abs_diff(i))
                    .and_then(|&j| water[j])
                    .unwrap_or(fallback)
            })
        })
        .collect();

    // 3. Marker and suit fractions of every pixel in the box: the pixel as
    // a mix m·M + s·S + w·W with m + s + w = 1, least squares over the
    // three channels (the marker is nearly black, so without the sum
    // constraint any darker water would read as marker). Darker water (tile
    // grout: 0.8 W) still reads as m ≈ 0.22, which the grow level stays above.
    let mut frac = vec![0.0f32; rw * rh];
    let mut suit = vec![0.0f32; rw * rh];
    let (mk, st) = (s.marker_rgb, s.suit_rgb);
    for ry in 0..rh {
        let wc = water[ry];
        let a1 = [st[0] - mk[0], st[1] - mk[1], st[2] - mk[2]];
        let a2 = [wc[0] - mk[0], wc[1] - mk[1], wc[2] - mk[2]];
        let dot = |x: [f32; 3], y: [f32; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
        let (g11, g12, g22) = (dot(a1, a1), dot(a1, a2), dot(a2, a2));
        let det = g11 * g22 - g12 * g12;
        if det.abs() < 1e-3 {
            continue;
        }
        // Rows of (AᵀA)⁻¹Aᵀ.
        let ps: [f32; 3] = std::array::from_fn(|c| (g22 * a1[c] - g12 * a2[c]) / det);
        let pw: [f32; 3] = std::array::from_fn(|c| (g11 * a2[c] - g12 * a1[c]) / det);
        let y = ry0 + ry;
        let row = &img.data[(y * w + rx0) * 3..(y * w + rx1 + 1) * 3];
        let fo = &mut frac[ry * rw..(ry + 1) * rw];
        let so = &mut suit[ry * rw..(ry + 1) * rw];
        for ((o, so), p) in fo.iter_mut().zip(so.iter_mut()).zip(row.chunks_exact(3)) {
            let d = [
                p[0] as f32 - mk[0],
                p[1] as f32 - mk[1],
                p[2] as f32 - mk[2],
            ];
            let sf = ps[0] * d[0] + ps[1] * d[1] + ps[2] * d[2];
            let wf = pw[0] * d[0] + pw[1] * d[1] + pw[2] * d[2];
            *o = 1.0 - sf - wf;
            *so = sf;
        }
    }

    // 4. Blobs: seeds flood-filled into the grow level (8-connected).
    let mut seen = vec![false; rw * rh];
    let mut stack: Vec<usize> = Vec::new();
    for start in 0..rw * rh {
        if seen[start] || frac[start] < s.seed_fraction {
            continue;
        }
        let mut blob = Blob {
            centre: [0.0, 0.0],
            mass: 0.0,
            pixels: Vec::new(),
            minor_sd_px: 0.0,
        };
        seen[start] = true;
        stack.push(start);
        let (mut mu, mut mv) = (0.0f64, 0.0f64);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % rw, i / rw);
            let wgt = frac[i].min(1.0);
            let (gx, gy) = (rx0 + x, ry0 + y);
            blob.pixels.push((gx as u16, gy as u16, wgt));
            blob.mass += wgt as f64;
            mu += wgt as f64 * (gx as f64 + 0.5);
            mv += wgt as f64 * (gy as f64 + 0.5);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= rw as i64 || ny >= rh as i64 {
                        continue;
                    }
                    let j = ny as usize * rw + nx as usize;
                    if !seen[j] && frac[j] >= s.grow_fraction {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            if blob.pixels.len() > 20_000 {
                break;
            }
        }
        stack.clear();
        let on_suit = |b: &Blob, frac: &[f32], suit: &[f32], s: &TrackerSettings| -> bool {
            // The ring just outside the blob must be mostly suit: a marker
            // sits on the suit; grout lines and the lane line sit in water.
            let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
            for &(x, y, _) in &b.pixels {
                let (x, y) = (x as usize - rx0, y as usize - ry0);
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
            let (x0, y0) = (x0.saturating_sub(2), y0.saturating_sub(2));
            let (x1, y1) = ((x1 + 2).min(rw - 1), (y1 + 2).min(rh - 1));
            let (mut on, mut off) = (0usize, 0usize);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let i = y * rw + x;
                    if frac[i] >= s.grow_fraction {
                        continue;
                    }
                    // Any real share of suit: a fast foot's suit smears
                    // thin around its marker, water holds none.
                    if suit[i] > 0.2 {
                        on += 1;
                    } else {
                        off += 1;
                    }
                }
            }
            on * 100 >= 12 * (on + off).max(1)
        };
        if blob.mass > 2.0 && blob.pixels.len() < 20_000 && on_suit(&blob, &frac, &suit, s) {
            blob.centre = [mu / blob.mass, mv / blob.mass];
            det.blobs.push(blob);
        }
    }

    // 5. Flanks: a smeared marker's edges fall below the grow level (a
    // marker moving three diameters in the exposure peaks at a third), and
    // cutting them off biases the centroid towards where the smear is
    // widest. Each blob takes the faint pixels within `flank_px` steps of
    // it, nearest blob first; so few steps that a grout line, as dark as a
    // faint smear, adds only a stub.
    let mut owner = vec![u32::MAX; rw * rh];
    let mut front: Vec<(usize, u32)> = Vec::new();
    for (b, blob) in det.blobs.iter().enumerate() {
        for &(x, y, _) in &blob.pixels {
            let i = (y as usize - ry0) * rw + (x as usize - rx0);
            owner[i] = b as u32;
            front.push((i, b as u32));
        }
    }
    for _ in 0..s.flank_px {
        let mut next = Vec::new();
        for &(i, b) in &front {
            let (x, y) = (i % rw, i / rw);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= rw as i64 || ny >= rh as i64 {
                        continue;
                    }
                    let j = ny as usize * rw + nx as usize;
                    if owner[j] == u32::MAX && !seen[j] && frac[j] >= s.flank_fraction {
                        owner[j] = b;
                        next.push((j, b));
                    }
                }
            }
        }
        for &(j, b) in &next {
            let blob = &mut det.blobs[b as usize];
            let w = frac[j].min(1.0);
            blob.pixels
                .push(((rx0 + j % rw) as u16, (ry0 + j / rw) as u16, w));
        }
        front = next;
    }
    for blob in &mut det.blobs {
        (blob.centre, blob.mass, blob.minor_sd_px) = blob_shape(&blob.pixels);
        // A sharp marker (a solid core) is placed by its core alone: where
        // it overhangs the suit's edge (toe and finger tips) the JPEG
        // slivers along the edge join it at a third of its darkness and
        // would pull the centroid by 2–5 px. A smear has no solid core and
        // keeps its flanks.
        let peak = blob.pixels.iter().fold(0.0f32, |m, p| m.max(p.2));
        if peak >= 0.85 {
            let core: Vec<(u16, u16, f32)> = blob
                .pixels
                .iter()
                .filter(|p| p.2 >= 0.5 * peak)
                .copied()
                .collect();
            if core.len() >= 5 {
                blob.centre = blob_shape(&core).0;
            }
        }
    }
    let f = Fractions {
        x0: rx0,
        y0: ry0,
        w: rw,
        h: rh,
        marker: frac,
        suit,
    };
    (det, Some(f))
}

/// One tracked point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedPoint {
    /// Pixels; NaN if never seen.
    pub px: [f64; 2],
    pub confidence: f64,
    /// Not measured in this frame: the prediction.
    pub predicted: bool,
}

/// A frame's result.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTrack {
    pub points: [TrackedPoint; N_POINTS],
    pub bbox: Option<[usize; 4]>,
    pub silhouette_px: usize,
    pub silhouette_centre: Option<[f64; 2]>,
    pub blobs: usize,
}

/// The whole sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackResult {
    pub frames: Vec<FrameTrack>,
    /// Frame the body order was read from.
    pub init_frame: Option<usize>,
    pub head_right: bool,
    /// Marker area in pixels from the first frame (the confidence scale).
    pub marker_mass_px: f64,
    pub notes: Vec<String>,
    /// How far the points can be trusted.
    pub quality: TrackingQuality,
}

/// One rigid link's image length over the frames where both its markers
/// were measured: for a swimmer filmed side on, the segments move in the
/// image plane and keep their lengths, so a spread means wrong or shifted
/// points (motion blur shortens a rotating segment's mean length by well
/// under 1 %).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkLength {
    pub name: &'static str,
    pub frames: usize,
    pub median_px: f64,
    /// RMS of (length / median − 1).
    pub rms_rel: f64,
    /// Largest |length / median − 1|.
    pub worst_rel: f64,
}

/// Figures for judging a tracked run (see [`TrackResult::quality_extras`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct TrackingQuality {
    /// Frames tracked (delivered by the camera).
    pub frames: usize,
    /// Frames the camera dropped between them (known only with times).
    pub frames_dropped: Option<usize>,
    /// Marker positions: 9 per frame.
    pub points: usize,
    /// Not measured (gaps for the solver).
    pub missing_points: usize,
    /// Missing or below [`LOW_CONFIDENCE`](crate::model::kinematics::LOW_CONFIDENCE).
    pub low_confidence_points: usize,
    /// Runs of consecutive missing positions, over all markers, counting
    /// dropped frames as missing.
    pub gaps: usize,
    /// The longest such run, frames.
    pub longest_gap_frames: usize,
    /// Positions found again from the rigid links rather than by motion.
    pub reacquired_points: usize,
    pub links: Vec<LinkLength>,
    /// Over all links' frames: RMS and largest relative deviation from each
    /// link's median length.
    pub link_length_rms_rel: f64,
    pub link_length_worst_rel: f64,
    pub worst_link: Option<&'static str>,
}

/// The links judged, by name (indices into [`MARKED`]).
const QUALITY_LINKS: [(&str, usize, usize); 7] = [
    ("foot", 0, 1),
    ("shank", 1, 2),
    ("thigh", 2, 3),
    ("trunk", 3, 6),
    ("arm", 6, 7),
    ("hand", 7, 8),
    ("pelvis", 4, 5),
];

impl TrackingQuality {
    fn of(
        frames: &[FrameTrack],
        dropped_before: &[usize],
        frames_dropped: Option<usize>,
        reacquired: usize,
    ) -> Self {
        let lc = crate::model::kinematics::LOW_CONFIDENCE;
        let mut q = TrackingQuality {
            frames: frames.len(),
            frames_dropped,
            points: frames.len() * MARKED.len(),
            reacquired_points: reacquired,
            ..Default::default()
        };
        let measured = |f: &FrameTrack, k: usize| {
            let p = f.points[MARKED[k].index()];
            !p.predicted && p.px[0].is_finite()
        };
        for k in 0..MARKED.len() {
            let mut run = 0usize;
            for (i, f) in frames.iter().enumerate() {
                let p = f.points[MARKED[k].index()];
                let seen = measured(f, k);
                if !seen {
                    q.missing_points += 1;
                }
                if !seen || p.confidence < lc {
                    q.low_confidence_points += 1;
                }
                let dropped = dropped_before.get(i).copied().unwrap_or(0);
                if dropped > 0 {
                    if run == 0 {
                        q.gaps += 1;
                    }
                    run += dropped;
                }
                if seen {
                    q.longest_gap_frames = q.longest_gap_frames.max(run);
                    run = 0;
                } else {
                    if run == 0 {
                        q.gaps += 1;
                    }
                    run += 1;
                }
            }
            q.longest_gap_frames = q.longest_gap_frames.max(run);
        }
        let (mut sq, mut n) = (0.0f64, 0usize);
        for (name, a, b) in QUALITY_LINKS {
            let mut len: Vec<f64> = frames
                .iter()
                .filter(|f| measured(f, a) && measured(f, b))
                .map(|f| {
                    d2(
                        f.points[MARKED[a].index()].px,
                        f.points[MARKED[b].index()].px,
                    )
                    .sqrt()
                })
                .collect();
            if len.is_empty() {
                continue;
            }
            let mut sorted = len.clone();
            sorted.sort_by(f64::total_cmp);
            let med = sorted[sorted.len() / 2];
            if med <= 0.0 {
                continue;
            }
            for l in &mut len {
                *l = *l / med - 1.0;
            }
            let ssq: f64 = len.iter().map(|e| e * e).sum();
            let worst = len.iter().fold(0.0f64, |w, e| w.max(e.abs()));
            sq += ssq;
            n += len.len();
            if q.worst_link.is_none() || worst > q.link_length_worst_rel {
                q.link_length_worst_rel = worst;
                q.worst_link = Some(name);
            }
            q.links.push(LinkLength {
                name,
                frames: len.len(),
                median_px: med,
                rms_rel: (ssq / len.len() as f64).sqrt(),
                worst_rel: worst,
            });
        }
        q.link_length_rms_rel = if n > 0 {
            (sq / n as f64).sqrt()
        } else {
            f64::NAN
        };
        if n == 0 {
            q.link_length_worst_rel = f64::NAN;
        }
        q
    }

    pub fn low_confidence_share(&self) -> f64 {
        self.low_confidence_points as f64 / self.points.max(1) as f64
    }

    pub fn missing_share(&self) -> f64 {
        self.missing_points as f64 / self.points.max(1) as f64
    }
}

impl TrackResult {
    /// Points as a pixel [`PointSeries`] with the given frame times. A
    /// position that was not measured is a gap (NaN), not its prediction:
    /// the solver bridges short gaps and refuses long ones rather than
    /// compute through a guess.
    pub fn to_point_series(&self, t_s: &[f64]) -> PointSeries {
        let mut s = PointSeries::new(Units::Pixels { px_per_m: None });
        for (f, t) in self.frames.iter().zip(t_s) {
            s.push(
                *t,
                std::array::from_fn(|i| {
                    let p = f.points[i];
                    if p.predicted {
                        [f64::NAN, f64::NAN]
                    } else {
                        p.px
                    }
                }),
                std::array::from_fn(|i| f.points[i].confidence),
            );
        }
        s
    }

    /// The tracking figures as `SolveInput::extra` keys (units in the
    /// names; shares and relative deviations are fractions, not percent):
    /// - `tracking_low_confidence_share`: marker positions missing or below
    ///   `LOW_CONFIDENCE` (0.5), over all 9 × frames;
    /// - `tracking_missing_share`: positions not measured (gaps);
    /// - `tracking_gaps`, `tracking_longest_gap_frames`: runs of missing
    ///   positions over the markers, dropped frames counted as missing;
    /// - `tracking_frames_dropped`: frames the camera dropped (null when the
    ///   tracker was given no times);
    /// - `tracking_reacquired_points`: positions found from the rigid links;
    /// - `tracking_link_length_rms_rel`, `tracking_link_length_worst_rel`,
    ///   `tracking_link_length_worst_link`: relative deviation of the rigid
    ///   links' image lengths (foot, shank, thigh, trunk, arm, hand, pelvis)
    ///   from each link's median over the run, RMS and largest;
    /// - `tracking_links`: the same per link.
    pub fn quality_extras(&self) -> Vec<(String, serde_json::Value)> {
        let q = &self.quality;
        let num = |x: f64| {
            serde_json::Number::from_f64(x)
                .map_or(serde_json::Value::Null, serde_json::Value::Number)
        };
        vec![
            (
                "tracking_low_confidence_share".into(),
                num(q.low_confidence_share()),
            ),
            ("tracking_missing_share".into(), num(q.missing_share())),
            ("tracking_gaps".into(), q.gaps.into()),
            (
                "tracking_longest_gap_frames".into(),
                q.longest_gap_frames.into(),
            ),
            (
                "tracking_frames_dropped".into(),
                q.frames_dropped.map_or(serde_json::Value::Null, Into::into),
            ),
            (
                "tracking_reacquired_points".into(),
                q.reacquired_points.into(),
            ),
            (
                "tracking_link_length_rms_rel".into(),
                num(q.link_length_rms_rel),
            ),
            (
                "tracking_link_length_worst_rel".into(),
                num(q.link_length_worst_rel),
            ),
            (
                "tracking_link_length_worst_link".into(),
                q.worst_link.map_or(serde_json::Value::Null, Into::into),
            ),
            (
                "tracking_links".into(),
                serde_json::to_value(&q.links).unwrap_or(serde_json::Value::Null),
            ),
        ]
    }

    pub fn mean_confidence(&self) -> f64 {
        let mut v = Vec::new();
        for f in &self.frames {
            for l in MARKED {
                v.push(f.points[l.index()].confidence);
            }
        }
        v.iter().sum::<f64>() / v.len().max(1) as f64
    }
}

fn d2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Minor-axis standard deviation of a disc of this area (pixels): r/2.
fn disc_sd(mass_px: f64) -> f64 {
    0.5 * (mass_px.max(0.0) / std::f64::consts::PI).sqrt()
}

/// A marker, sharp or smeared, is at least this fraction of a disc's width
/// across ([`disc_sd`]); JPEG slivers along the suit's edge (2–3 px thick)
/// are well under, and a disc's JPEG-softened edge only widens it.
const DISC_WIDTH: f64 = 0.7;

/// A "still" frame: after dropping specks and edge slivers, exactly nine blobs of about the
/// same mass (no marker smeared into ghosts by motion blur).
fn still_blobs(blobs: &[Blob]) -> Option<Vec<Blob>> {
    let round = |b: &&Blob| b.minor_sd_px >= DISC_WIDTH * disc_sd(b.mass);
    let max = blobs
        .iter()
        .filter(round)
        .map(|b| b.mass)
        .fold(0.0, f64::max);
    let keep: Vec<Blob> = blobs
        .iter()
        .filter(round)
        .filter(|b| b.mass >= 0.25 * max)
        .cloned()
        .collect();
    if keep.len() != 9 {
        return None;
    }
    let mut m: Vec<f64> = keep.iter().map(|b| b.mass).collect();
    m.sort_by(f64::total_cmp);
    let med = m[4];
    (m[0] > 0.6 * med && m[8] < 1.5 * med).then_some(keep)
}

/// Orders nine blobs along the body. The hip cluster is the tightest
/// triple; of it the hip is lowest in the image (the pelvis markers are on
/// the back, up for a prone swimmer). The other six make the chain toe,
/// ankle, knee | shoulder, wrist, finger tip whose segment lengths best fit
/// the expected proportions (`segment_ratios`, one common scale). Returns
/// blob indices in `MARKED` order and whether the head is towards +u.
fn body_order(
    blobs: &[Blob],
    ratios: &[f64; 6],
    head_right: Option<bool>,
) -> Option<(Vec<usize>, bool)> {
    if blobs.len() != 9 {
        return None;
    }
    let c = |i: usize| blobs[i].centre;
    let mut best: Option<([usize; 3], f64)> = None;
    for i in 0..9 {
        for j in i + 1..9 {
            for k in j + 1..9 {
                let m = d2(c(i), c(j)).max(d2(c(i), c(k))).max(d2(c(j), c(k)));
                if best.is_none_or(|b| m < b.1) {
                    best = Some(([i, j, k], m));
                }
            }
        }
    }
    let (cluster, spread2) = best?;
    let extent = (0..9)
        .flat_map(|i| (0..9).map(move |j| (i, j)))
        .map(|(i, j)| d2(c(i), c(j)))
        .fold(0.0, f64::max)
        .sqrt();
    if spread2.sqrt() > 0.15 * extent {
        return None;
    }
    let hip = *cluster
        .iter()
        .max_by(|&&a, &&b| c(a)[1].total_cmp(&c(b)[1]))?;
    let rest: Vec<usize> = (0..9).filter(|i| !cluster.contains(i)).collect();
    let perms3 = |v: [usize; 3]| {
        [
            [v[0], v[1], v[2]],
            [v[0], v[2], v[1]],
            [v[1], v[0], v[2]],
            [v[1], v[2], v[0]],
            [v[2], v[0], v[1]],
            [v[2], v[1], v[0]],
        ]
    };
    let mut best_chain: Option<([usize; 7], f64)> = None;
    for mask in 0u32..64 {
        if mask.count_ones() != 3 {
            continue;
        }
        let leg: Vec<usize> = (0..6)
            .filter(|b| mask & (1 << b) != 0)
            .map(|b| rest[b])
            .collect();
        let arm: Vec<usize> = (0..6)
            .filter(|b| mask & (1 << b) == 0)
            .map(|b| rest[b])
            .collect();
        for l in perms3([leg[0], leg[1], leg[2]]) {
            for a in perms3([arm[0], arm[1], arm[2]]) {
                let chain = [l[0], l[1], l[2], hip, a[0], a[1], a[2]];
                let d: Vec<f64> = chain
                    .windows(2)
                    .map(|w| d2(c(w[0]), c(w[1])).sqrt())
                    .collect();
                let sc = d.iter().zip(ratios).map(|(d, r)| d * r).sum::<f64>()
                    / ratios.iter().map(|r| r * r).sum::<f64>();
                if sc <= 0.0 {
                    continue;
                }
                let score: f64 = d
                    .iter()
                    .zip(ratios)
                    .map(|(d, r)| (d / (sc * r) - 1.0).powi(2))
                    .sum();
                if best_chain.is_none_or(|b| score < b.1) {
                    best_chain = Some((chain, score));
                }
            }
        }
    }
    let (ch, score) = best_chain?;
    if score > 1.0 {
        return None;
    }
    let right = c(ch[6])[0] > c(ch[0])[0];
    if head_right.is_some_and(|h| h != right) {
        return None;
    }
    // Pelvis markers: the lower one is nearer the toes along the trunk.
    let trunk = [c(ch[4])[0] - c(hip)[0], c(ch[4])[1] - c(hip)[1]];
    let along = |i: usize| (c(i)[0] - c(hip)[0]) * trunk[0] + (c(i)[1] - c(hip)[1]) * trunk[1];
    let mut pel: Vec<usize> = cluster.iter().copied().filter(|&i| i != hip).collect();
    pel.sort_by(|&a, &b| along(a).total_cmp(&along(b)));
    Some((
        vec![
            ch[0], ch[1], ch[2], hip, pel[0], pel[1], ch[4], ch[5], ch[6],
        ],
        right,
    ))
}

/// Per-landmark track state.
#[derive(Clone, Default)]
struct Track {
    /// Recent positions (newest last), measured or coasted.
    hist: Vec<[f64; 2]>,
    misses: usize,
    /// Running mean square of the prediction's error, px².
    innov2: Option<f64>,
}

impl Track {
    /// Constant acceleration from three measured positions (a marker on a
    /// kicking leg curves: about 2 px of error a frame for the t1 toe, where
    /// constant velocity would be off by 7); a slowing velocity while
    /// coasting, since an acceleration taken from predictions compounds.
    fn predict(&self) -> Option<[f64; 2]> {
        let h = &self.hist;
        let n = h.len();
        match n {
            0 => None,
            1 => Some(h[0]),
            _ if n == 2 => Some([
                2.0 * h[n - 1][0] - h[n - 2][0],
                2.0 * h[n - 1][1] - h[n - 2][1],
            ]),
            // Coasting: each step keeps 0.7 of the last, so a lost marker
            // drifts at most 2.3 frames' motion instead of running away.
            _ if self.misses > 0 => Some([
                h[n - 1][0] + 0.7 * (h[n - 1][0] - h[n - 2][0]),
                h[n - 1][1] + 0.7 * (h[n - 1][1] - h[n - 2][1]),
            ]),
            _ => {
                let (a, b, c) = (h[n - 1], h[n - 2], h[n - 3]);
                Some([
                    3.0 * a[0] - 3.0 * b[0] + c[0],
                    3.0 * a[1] - 3.0 * b[1] + c[1],
                ])
            }
        }
    }
    /// How far off the prediction may be (px): twice its recent RMS error,
    /// from the gate's 0.4 before there is a history, widening while coasting.
    fn sigma(&self, gate_px: f64) -> f64 {
        let rms = self.innov2.map_or(0.4 * gate_px, f64::sqrt);
        let early = match self.hist.len() {
            0 | 1 => 3.0,
            2 => 1.5,
            _ => 1.0,
        };
        (2.0 * rms).clamp(3.0, 0.4 * gate_px) * early * (1.0 + self.misses as f64)
    }
    /// Frames the camera dropped: the history's motion no longer links up
    /// with the next frame, only its last position does.
    fn skip(&mut self, frames: usize) {
        if let Some(&last) = self.hist.last() {
            self.hist.clear();
            self.hist.push(last);
        }
        self.misses += frames;
    }
    fn learn(&mut self, err_px: f64, gate_px: f64) {
        let prev = self.innov2.unwrap_or((0.4 * gate_px).powi(2));
        self.innov2 = Some(0.8 * prev + 0.2 * err_px * err_px);
    }
    fn push(&mut self, p: [f64; 2], measured: bool) {
        // Coasted positions are guesses: a re-acquired marker's motion
        // starts again from what is measured.
        if measured && self.misses > 0 {
            self.hist.clear();
        }
        self.hist.push(p);
        if self.hist.len() > 3 {
            self.hist.remove(0);
        }
        self.misses = if measured { 0 } else { self.misses + 1 };
    }
}

/// A blob, or one marker's share of a blob that holds several.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    centre: [f64; 2],
    mass: f64,
    shared: bool,
}

/// Candidates for one frame: blobs heavy enough to be a marker (specks of
/// noise and compression are not); a blob heavy enough for several markers
/// whose predictions lie on it is split between them pixel by pixel
/// (k-means seeded at the predictions), which is how the hip cluster's
/// markers come apart when motion blur merges them.
fn candidates(blobs: &[Blob], pred: &[[f64; 2]], expected: f64) -> Vec<Candidate> {
    let reach = (expected / std::f64::consts::PI).sqrt() + 3.0;
    let mut out = Vec::new();
    let min_sd = DISC_WIDTH * disc_sd(expected);
    for b in &join_fragments(blobs, expected) {
        if b.mass < 0.35 * expected || b.minor_sd_px < min_sd {
            continue;
        }
        let k = (b.mass / expected).round() as usize;
        let mut near: Vec<(usize, f64)> = Vec::new();
        if k >= 2 {
            for (j, p) in pred.iter().enumerate() {
                if !p[0].is_finite() {
                    continue;
                }
                let d = b
                    .pixels
                    .iter()
                    .map(|&(x, y, _)| d2(*p, [x as f64 + 0.5, y as f64 + 0.5]))
                    .fold(f64::INFINITY, f64::min)
                    .sqrt();
                if d <= reach {
                    near.push((j, d));
                }
            }
            near.sort_by(|a, b| a.1.total_cmp(&b.1));
            near.truncate(k);
        }
        let mut centres: Vec<[f64; 2]> = near.iter().map(|&(j, _)| pred[j]).collect();
        // Clearly several markers but too few predictions on it (after a
        // gap, predictions drift off the merged hip cluster and it would
        // never come apart again): seed the rest at the pixels farthest
        // from the seeds so far.
        let clearly = if k >= 2 {
            ((b.mass / expected) + 0.3).floor().clamp(1.0, 3.0) as usize
        } else {
            1
        };
        while centres.len() < clearly {
            let far = b
                .pixels
                .iter()
                .filter(|p| p.2 >= 0.5)
                .map(|&(x, y, _)| [x as f64 + 0.5, y as f64 + 0.5])
                .max_by(|p, q| {
                    let dist = |a: &[f64; 2]| {
                        if centres.is_empty() {
                            d2(*a, b.centre)
                        } else {
                            centres
                                .iter()
                                .map(|c| d2(*a, *c))
                                .fold(f64::INFINITY, f64::min)
                        }
                    };
                    dist(p).total_cmp(&dist(q))
                });
            match far {
                Some(f) => centres.push(f),
                None => break,
            }
        }
        if centres.len() < 2 {
            out.push(Candidate {
                centre: b.centre,
                mass: b.mass,
                shared: false,
            });
            continue;
        }
        let mut acc = vec![[0.0f64; 3]; centres.len()];
        for _ in 0..6 {
            acc.iter_mut().for_each(|a| *a = [0.0; 3]);
            for &(x, y, w) in &b.pixels {
                let p = [x as f64 + 0.5, y as f64 + 0.5];
                let j = (0..centres.len())
                    .min_by(|&i, &k| d2(p, centres[i]).total_cmp(&d2(p, centres[k])))
                    .unwrap_or(0);
                let w = w as f64;
                acc[j][0] += w * p[0];
                acc[j][1] += w * p[1];
                acc[j][2] += w;
            }
            for (c, a) in centres.iter_mut().zip(&acc) {
                if a[2] > 0.0 {
                    *c = [a[0] / a[2], a[1] / a[2]];
                }
            }
        }
        for (c, a) in centres.iter().zip(&acc) {
            if a[2] >= 0.35 * expected {
                out.push(Candidate {
                    centre: *c,
                    mass: a[2],
                    shared: true,
                });
            }
        }
    }
    out
}

/// A fast marker's smear peaks near the blob levels, so noise can cut it
/// in two: light blobs (under 3/4 of a marker) that touch, and together
/// weigh no more than a marker and a bit, are joined.
fn join_fragments(blobs: &[Blob], expected: f64) -> Vec<Blob> {
    let mut out: Vec<Blob> = blobs.to_vec();
    let light = |b: &Blob| b.mass < 0.75 * expected && b.mass >= 0.1 * expected;
    let bbox = |b: &Blob| {
        b.pixels
            .iter()
            .fold([u16::MAX, u16::MAX, 0, 0], |r, &(x, y, _)| {
                [r[0].min(x), r[1].min(y), r[2].max(x), r[3].max(y)]
            })
    };
    loop {
        let mut join: Option<(usize, usize)> = None;
        'pairs: for i in 0..out.len() {
            if !light(&out[i]) {
                continue;
            }
            let bi = bbox(&out[i]);
            for j in i + 1..out.len() {
                if !light(&out[j]) || out[i].mass + out[j].mass > 1.35 * expected {
                    continue;
                }
                let bj = bbox(&out[j]);
                if bi[0] > bj[2] + 3 || bj[0] > bi[2] + 3 || bi[1] > bj[3] + 3 || bj[1] > bi[3] + 3
                {
                    continue;
                }
                let touch = out[i].pixels.iter().any(|&(x, y, _)| {
                    out[j]
                        .pixels
                        .iter()
                        .any(|&(u, v, _)| x.abs_diff(u) <= 2 && y.abs_diff(v) <= 2)
                });
                if touch {
                    join = Some((i, j));
                    break 'pairs;
                }
            }
        }
        let Some((i, j)) = join else {
            return out;
        };
        let b = out.swap_remove(j);
        let a = &mut out[i];
        let m = a.mass + b.mass;
        a.centre = [
            (a.centre[0] * a.mass + b.centre[0] * b.mass) / m,
            (a.centre[1] * a.mass + b.centre[1] * b.mass) / m,
        ];
        a.mass = m;
        a.pixels.extend(b.pixels);
        a.minor_sd_px = blob_shape(&a.pixels).2;
    }
}

/// Minimum-cost assignment of rows to distinct columns (`rows ≤ columns`),
/// the Hungarian method; returns each row's column.
fn hungarian(cost: &[Vec<f64>]) -> Vec<usize> {
    let n = cost.len();
    let m = cost.first().map_or(0, |r| r.len());
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; m + 1]);
    let (mut p, mut way) = (vec![0usize; m + 1], vec![0usize; m + 1]);
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=m {
                if !used[j] {
                    let cur = cost[i0 - 1][j - 1] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![usize::MAX; n];
    for j in 1..=m {
        if p[j] != 0 {
            out[p[j] - 1] = j - 1;
        }
    }
    out
}

/// Marker pairs whose image distance a rigid body keeps (indices into
/// [`MARKED`]): the leg segments, the three pelvis markers, trunk and arm.
/// Their lengths are read off the first still frame, not assumed.
const LINKS: [(usize, usize); 9] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (4, 3),
    (5, 3),
    (4, 5),
    (6, 3),
    (7, 6),
    (8, 7),
];
/// The leg chain outward from the hip: a coasted leg marker keeps its
/// segment length from its (already placed) parent.
const LEG: [(usize, usize); 3] = [(2, 3), (1, 2), (0, 1)];
/// The pelvis cluster, rigid: hip, pelvis lower, pelvis upper.
const PELVIS: [usize; 3] = [3, 4, 5];

/// A link is broken when its length is off by more than this: a wrong
/// assignment moves a marker by a marker spacing or more, while blur
/// shortens a rotating segment's mean length by well under 1 %.
fn link_tolerance(len: f64) -> f64 {
    (0.1 * len).max(4.0)
}

/// The cost of leaving a marker unassigned: a candidate is taken only
/// within four of its prediction's sigmas (less the link errors).
const MISS_COST: f64 = 16.0;

/// Per marker in one frame: centre, mass, shared.
type Measurement = Option<([f64; 2], f64, bool)>;

/// One frame's assignment: candidates to markers by minimum total cost,
/// the normalised distance from the prediction plus the rigid links'
/// length errors against the partners' predictions (a marker may stay
/// unassigned at [`MISS_COST`]); then the links checked
/// between the assigned: of a broken link's two ends the one further from
/// its prediction is dropped.
fn assign_frame(
    cands: &[Candidate],
    pred: &[[f64; 2]],
    gate: &[f64],
    sigma: &[f64],
    misses: &[usize],
    links: &[f64],
) -> Vec<Measurement> {
    let k = pred.len();
    let nc = cands.len();
    const BIG: f64 = 1e12;
    let near = |j: usize| -> Vec<usize> {
        if !pred[j][0].is_finite() {
            return Vec::new();
        }
        (0..nc)
            .filter(|&c| d2(pred[j], cands[c].centre).sqrt() <= gate[j])
            .collect()
    };
    let dist_cost = |j: usize, c: usize| (d2(pred[j], cands[c].centre).sqrt() / sigma[j]).powi(2);
    let link_cost = |li: usize, p: [f64; 2], q: [f64; 2], slack: usize| {
        let e = d2(p, q).sqrt() - links[li];
        (e / (link_tolerance(links[li]) * (1.0 + slack as f64))).powi(2)
    };

    // The pelvis markers first, jointly: they are closer together than a
    // frame's motion can be, so one by one the nearest blob is often a
    // neighbour's; as a rigid triple they are unambiguous.
    let mut pelvis: [Option<usize>; 3] = [None; 3];
    {
        let opts: Vec<Vec<Option<usize>>> = PELVIS
            .iter()
            .map(|&j| {
                let mut v: Vec<Option<usize>> = near(j).into_iter().map(Some).collect();
                v.push(None);
                v
            })
            .collect();
        // A full triple that keeps the rigid triangle (its sides 11, 19
        // and 23 px at 640×480 differ by more than this tolerance, so a
        // permutation cannot) is right whatever the predictions say: after
        // frames dropped unseen they are off by more than the spacing.
        let tight = |len: f64| (0.1 * len).max(2.5);
        let mut best_full: Option<([Option<usize>; 3], f64)> = None;
        for &a in opts[0].iter().flatten() {
            for &b in opts[1].iter().flatten() {
                for &c in opts[2].iter().flatten() {
                    if a == b || a == c || b == c {
                        continue;
                    }
                    let pick = [a, b, c];
                    let rigid = LINKS.iter().enumerate().all(|(li, &(x, y))| {
                        match (
                            PELVIS.iter().position(|&j| j == x),
                            PELVIS.iter().position(|&j| j == y),
                        ) {
                            (Some(ix), Some(iy)) => {
                                let d = d2(cands[pick[ix]].centre, cands[pick[iy]].centre).sqrt();
                                (d - links[li]).abs() <= tight(links[li])
                            }
                            _ => true,
                        }
                    });
                    if !rigid {
                        continue;
                    }
                    let cost: f64 = PELVIS
                        .iter()
                        .enumerate()
                        .map(|(i, &j)| dist_cost(j, pick[i]))
                        .sum();
                    if best_full.is_none_or(|b| cost < b.1) {
                        best_full = Some(([Some(a), Some(b), Some(c)], cost));
                    }
                }
            }
        }
        let mut best = f64::INFINITY;
        if let Some((pick, _)) = best_full {
            pelvis = pick;
            best = f64::NEG_INFINITY;
        }
        for &a in &opts[0] {
            for &b in &opts[1] {
                for &c in &opts[2] {
                    let pick = [a, b, c];
                    let used: Vec<usize> = pick.iter().flatten().copied().collect();
                    if (1..used.len()).any(|i| used[..i].contains(&used[i])) {
                        continue;
                    }
                    let mut cost = 0.0;
                    for (i, &j) in PELVIS.iter().enumerate() {
                        cost += pick[i].map_or(MISS_COST, |c| dist_cost(j, c));
                    }
                    for (li, &(x, y)) in LINKS.iter().enumerate() {
                        let (Some(ix), Some(iy)) = (
                            PELVIS.iter().position(|&j| j == x),
                            PELVIS.iter().position(|&j| j == y),
                        ) else {
                            continue;
                        };
                        if let (Some(cx), Some(cy)) = (pick[ix], pick[iy]) {
                            cost += link_cost(li, cands[cx].centre, cands[cy].centre, 0);
                        }
                    }
                    if cost < best {
                        best = cost;
                        pelvis = pick;
                    }
                }
            }
        }
    }
    let taken: Vec<usize> = pelvis.iter().flatten().copied().collect();
    // Where a partner is: its blob if the pelvis step took one, else its
    // prediction (with the slack its coasting earns).
    let partner = |o: usize| -> Option<([f64; 2], usize)> {
        if let Some(i) = PELVIS.iter().position(|&j| j == o)
            && let Some(c) = pelvis[i]
        {
            return Some((cands[c].centre, 0));
        }
        pred[o][0].is_finite().then_some((pred[o], misses[o]))
    };
    let cost: Vec<Vec<f64>> = (0..k)
        .map(|j| {
            let mut row = vec![BIG; nc + k];
            row[nc + j] = MISS_COST;
            if let Some(i) = PELVIS.iter().position(|&p| p == j) {
                // Settled above: its blob at no cost, or a miss.
                if let Some(c) = pelvis[i] {
                    row[c] = 0.0;
                }
                return row;
            }
            for c in near(j) {
                if taken.contains(&c) {
                    continue;
                }
                // Distances to the link partners should be their lengths:
                // this keeps a marker off its neighbour's blob when its own
                // is faint or hidden.
                let mut lc = 0.0;
                for (li, &(a, b)) in LINKS.iter().enumerate() {
                    let other = if a == j {
                        b
                    } else if b == j {
                        a
                    } else {
                        continue;
                    };
                    if let Some((q, slack)) = partner(other) {
                        lc += link_cost(li, cands[c].centre, q, slack);
                    }
                }
                row[c] = dist_cost(j, c) + lc;
            }
            row
        })
        .collect();
    let cols = hungarian(&cost);
    let mut out: Vec<Measurement> = (0..k)
        .map(|j| {
            let c = cols[j];
            (c < nc && cost[j][c] < BIG).then(|| (cands[c].centre, cands[c].mass, cands[c].shared))
        })
        .collect();
    loop {
        let mut worst: Option<(usize, f64)> = None;
        for (li, &(a, b)) in LINKS.iter().enumerate() {
            let (Some(pa), Some(pb)) = (out[a], out[b]) else {
                continue;
            };
            let err = (d2(pa.0, pb.0).sqrt() - links[li]).abs();
            if err > link_tolerance(links[li]) {
                let off = |j: usize, p: [f64; 2]| d2(p, pred[j]).sqrt() / sigma[j];
                let drop = if off(a, pa.0) >= off(b, pb.0) { a } else { b };
                let score = err / link_tolerance(links[li]);
                if worst.is_none_or(|w| score > w.1) {
                    worst = Some((drop, score));
                }
            }
        }
        match worst {
            Some((j, _)) => out[j] = None,
            None => break,
        }
    }
    out
}

/// Rotation and translation taking template points `q` onto `p` (two or
/// more pairs, least squares).
fn rigid_fit(q: &[[f64; 2]], p: &[[f64; 2]]) -> ([f64; 2], [f64; 2], [f64; 2]) {
    let n = q.len() as f64;
    let cq = [
        q.iter().map(|v| v[0]).sum::<f64>() / n,
        q.iter().map(|v| v[1]).sum::<f64>() / n,
    ];
    let cp = [
        p.iter().map(|v| v[0]).sum::<f64>() / n,
        p.iter().map(|v| v[1]).sum::<f64>() / n,
    ];
    let (mut sc, mut ss) = (0.0, 0.0);
    for (a, b) in q.iter().zip(p) {
        let (x, y) = (a[0] - cq[0], a[1] - cq[1]);
        let (u, v) = (b[0] - cp[0], b[1] - cp[1]);
        sc += x * u + y * v;
        ss += x * v - y * u;
    }
    let th = ss.atan2(sc);
    (cq, cp, [th.cos(), th.sin()])
}

/// Tracks a sequence of detections taken as consecutive frames of a steady
/// camera. With frame times, use [`track_with_times`]: frames a camera
/// dropped are then known, not guessed.
pub fn track(detections: &[Detection], s: &TrackerSettings) -> TrackResult {
    track_inner(detections, None, s)
}

/// [`track`] with each detection's frame time (seconds, increasing). A step
/// longer than 1.5 × the median step is frames the camera dropped: across
/// it no motion is extrapolated (a t1 kick turns in a dozen frames), and the
/// leg is found again from the hip by its segment lengths.
pub fn track_with_times(detections: &[Detection], t_s: &[f64], s: &TrackerSettings) -> TrackResult {
    track_inner(detections, Some(t_s), s)
}

/// A marker placed from its chain's parent by link length: (marker, parent,
/// link index into [`LINKS`], least cosine between the segment and the
/// chain's direction). The leg hangs from the hip towards the feet (the
/// thigh behind the hip; a flexed knee or a pointed foot may turn the next
/// segment up to 120° from that), the trunk and arm towards the head.
type ChainStep = (usize, usize, usize, f64);
const LEG_CHAIN: [ChainStep; 3] = [(2, 3, 2, 0.0), (1, 2, 1, -0.5), (0, 1, 0, -0.5)];
const ARM_CHAIN: [ChainStep; 3] = [(6, 3, 6, 0.7), (7, 6, 7, 0.3), (8, 7, 8, 0.3)];

/// Two placements of a chain whose costs differ by less than this are
/// ambiguous: neither is taken (a gap, not a guess).
const AMBIGUOUS_COST: f64 = 2.0;

/// Re-places a chain from its first missing marker outwards by the rigid
/// links: each marker on a blob at its segment's length (within
/// [`link_tolerance`]) from its parent, pointing the chain's way, the blobs
/// the rest of the body took excluded (the markers further out are placed
/// afresh too: a marker that took its missing parent's blob is moved back).
/// The placement finding most markers at the least link error is taken if
/// it finds more than are known now, and only as far as it is clearly
/// better than the next best (else what the two agree on). Returns the new
/// tail: each marker with its candidate, or None (a gap).
#[allow(clippy::too_many_arguments)]
fn place_chain(
    chain: &[ChainStep],
    cands: &[Candidate],
    used: &[bool],
    cand_of: &[Option<usize>],
    known: &[Option<[f64; 2]>],
    dir: [f64; 2],
    links: &[f64],
    pred: &[[f64; 2]],
    sigma: &[f64],
) -> Vec<(usize, Option<usize>)> {
    let Some(i) = (0..chain.len()).find(|&i| known[chain[i].0].is_none()) else {
        return Vec::new();
    };
    let Some(anchor) = known[chain[i].1] else {
        return Vec::new();
    };
    let tail = &chain[i..];
    let known_tail = tail.iter().filter(|t| known[t.0].is_some()).count();
    let mut free = used.to_vec();
    for t in tail {
        if let Some(c) = cand_of[t.0] {
            free[c] = false;
        }
    }
    type Ctx<'a> = (
        &'a [ChainStep],
        &'a [Candidate],
        &'a [bool],
        [f64; 2],
        &'a [f64],
        &'a [[f64; 2]],
        &'a [f64],
    );
    fn dfs(
        k: usize,
        from: [f64; 2],
        cost: f64,
        ctx: &Ctx,
        picks: &mut Vec<usize>,
        sols: &mut Vec<(usize, f64, Vec<usize>)>,
    ) {
        let (chain, cands, used, dir, links, pred, sigma) = *ctx;
        sols.push((picks.len(), cost, picks.clone()));
        if k == chain.len() || sols.len() > 4096 {
            return;
        }
        let (m, _, li, min_cos) = chain[k];
        let len = links[li];
        for (c, cand) in cands.iter().enumerate() {
            if used[c] || picks.contains(&c) {
                continue;
            }
            let p = cand.centre;
            let d = d2(from, p).sqrt();
            let e = (d - len) / link_tolerance(len);
            if e.abs() > 1.0 || d < 1e-9 {
                continue;
            }
            let cos = ((p[0] - from[0]) * dir[0] + (p[1] - from[1]) * dir[1]) / d;
            if cos < min_cos {
                continue;
            }
            // A weak pull towards the prediction, where there is one.
            let pc = if pred[m][0].is_finite() {
                (d2(p, pred[m]).sqrt() / (3.0 * sigma[m])).powi(2).min(1.0)
            } else {
                0.0
            };
            picks.push(c);
            dfs(k + 1, p, cost + e * e + pc, ctx, picks, sols);
            picks.pop();
        }
    }
    let mut sols = Vec::new();
    let ctx: Ctx = (tail, cands, &free, dir, links, pred, sigma);
    dfs(0, anchor, 0.0, &ctx, &mut Vec::new(), &mut sols);
    let most = sols.iter().map(|s| s.0).max().unwrap_or(0);
    if most <= known_tail {
        return Vec::new();
    }
    let mut best: Vec<&(usize, f64, Vec<usize>)> = sols.iter().filter(|s| s.0 == most).collect();
    best.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut take = best[0].2.clone();
    if let Some(r) = best.get(1)
        && r.1 < best[0].1 + AMBIGUOUS_COST
    {
        let agree = take.iter().zip(&r.2).take_while(|(x, y)| x == y).count();
        take.truncate(agree);
    }
    if take.len() <= known_tail {
        return Vec::new();
    }
    tail.iter()
        .enumerate()
        .map(|(n, t)| (t.0, take.get(n).copied()))
        .collect()
}

/// After a marker has been lost this many frames its motion is no longer
/// extrapolated; it is found again only from its chain by the rigid links.
const MAX_COAST_FRAMES: usize = 3;

fn track_inner(detections: &[Detection], t_s: Option<&[f64]>, s: &TrackerSettings) -> TrackResult {
    let nf = detections.len();
    let empty = TrackedPoint {
        px: [f64::NAN, f64::NAN],
        confidence: 0.0,
        predicted: true,
    };
    let mut frames: Vec<FrameTrack> = detections
        .iter()
        .map(|d| FrameTrack {
            points: [empty; N_POINTS],
            bbox: d.bbox,
            silhouette_px: d.silhouette_px,
            silhouette_centre: d.silhouette_centre,
            blobs: d.blobs.len(),
        })
        .collect();
    let mut notes = Vec::new();
    // Frames the camera dropped before each frame, from the times.
    let dropped_before: Vec<usize> = match t_s {
        Some(t) if t.len() == nf && nf >= 3 => {
            let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            steps.sort_by(f64::total_cmp);
            let dt = steps[steps.len() / 2];
            (0..nf)
                .map(|f| {
                    if f == 0 || dt.is_nan() || dt <= 0.0 {
                        return 0;
                    }
                    let step = t[f] - t[f - 1];
                    if step > 1.5 * dt {
                        ((step / dt).round() as usize).saturating_sub(1)
                    } else {
                        0
                    }
                })
                .collect()
        }
        _ => vec![0; nf],
    };
    let frames_dropped = t_s.map(|_| dropped_before.iter().sum::<usize>());
    // Body order from the first still frame.
    let init = (0..nf).find_map(|f| {
        let still = still_blobs(&detections[f].blobs)?;
        let (order, right) = body_order(&still, &s.segment_ratios, s.head_right)?;
        Some((
            f,
            order
                .iter()
                .map(|&i| still[i].clone())
                .collect::<Vec<Blob>>(),
            right,
        ))
    });
    let Some((f0, start, right)) = init else {
        notes.push(
            "no frame shows the nine markers sharp and in body order: nothing tracked".into(),
        );
        let quality = TrackingQuality::of(&frames, &dropped_before, frames_dropped, 0);
        return TrackResult {
            frames,
            init_frame: None,
            head_right: s.head_right.unwrap_or(true),
            marker_mass_px: 0.0,
            notes,
            quality,
        };
    };
    let mut masses: Vec<f64> = start.iter().map(|b| b.mass).collect();
    masses.sort_by(f64::total_cmp);
    let expected = masses[masses.len() / 2].max(3.0);

    let links: Vec<f64> = LINKS
        .iter()
        .map(|&(a, b)| d2(start[a].centre, start[b].centre).sqrt())
        .collect();
    let pelvis_template: Vec<[f64; 2]> = PELVIS.iter().map(|&j| start[j].centre).collect();
    let head = if right { [1.0, 0.0] } else { [-1.0, 0.0] };

    let mut reacquired = 0usize;
    let mut restarts = 0usize;
    let mut run = |range: Box<dyn Iterator<Item = usize>>, frames: &mut Vec<FrameTrack>| {
        let mut tracks: Vec<Track> = vec![Track::default(); MARKED.len()];
        for (k, b) in start.iter().enumerate() {
            tracks[k].push(b.centre, true);
        }
        let mut prev: Option<usize> = None;
        for f in range {
            // Frames skipped since the previous one in this direction.
            let gap = prev.map_or(0, |p: usize| {
                let (a, b) = (p.min(f), p.max(f));
                dropped_before[a + 1..=b].iter().sum::<usize>()
            });
            prev = Some(f);
            if gap > 0 {
                for t in &mut tracks {
                    t.skip(gap);
                }
            }
            // The whole hip cluster lost: everything hangs from it, so start
            // again from body order on the next still frame.
            if PELVIS.iter().all(|&j| tracks[j].misses > 2)
                && let Some(still) = still_blobs(&detections[f].blobs)
                && let Some((order, _)) = body_order(&still, &s.segment_ratios, Some(right))
            {
                for (k, &i) in order.iter().enumerate() {
                    tracks[k] = Track::default();
                    tracks[k].push(still[i].centre, true);
                }
                restarts += 1;
            }
            let mut pred: Vec<[f64; 2]> = tracks
                .iter()
                .enumerate()
                .map(|(k, t)| {
                    // The legs are not extrapolated across a gap, nor any
                    // chain marker lost for long: they come back by links.
                    let chain = !PELVIS.contains(&k);
                    let leg = k <= 2;
                    if (leg && gap > 0) || (chain && t.misses > MAX_COAST_FRAMES) {
                        [f64::NAN, f64::NAN]
                    } else {
                        t.predict().unwrap_or([f64::NAN, f64::NAN])
                    }
                })
                .collect();
            let gate: Vec<f64> = tracks
                .iter()
                .map(|t| s.gate_px * (1.0 + 0.3 * t.misses.min(10) as f64))
                .collect();
            let sigma: Vec<f64> = tracks.iter().map(|t| t.sigma(s.gate_px)).collect();
            let cands = candidates(&detections[f].blobs, &pred, expected);
            let misses: Vec<usize> = tracks.iter().map(|t| t.misses).collect();
            let mut meas = assign_frame(&cands, &pred, &gate, &sigma, &misses, &links);
            // Frames dropped unseen (no times) show as a leg far from its
            // prediction or lost: then the legs are found by structure.
            let far = (0..3)
                .filter(|&k| {
                    meas[k].is_some_and(|m| {
                        pred[k][0].is_finite() && d2(m.0, pred[k]).sqrt() > 3.0 * sigma[k]
                    })
                })
                .count();
            let lost = (0..3).filter(|&k| meas[k].is_none()).count();
            if gap == 0 && (far >= 1 || lost >= 2) {
                for p in pred.iter_mut().take(3) {
                    *p = [f64::NAN, f64::NAN];
                }
                meas = assign_frame(&cands, &pred, &gate, &sigma, &misses, &links);
            }
            let mut pts: Vec<TrackedPoint> = (0..MARKED.len())
                .map(|k| match meas[k] {
                    Some((c, mass, shared)) => {
                        let r = mass / expected;
                        let cm = r.min(1.0 / r).clamp(0.0, 1.0).sqrt();
                        let dd = d2(pred[k], c).sqrt();
                        // A wrong blob is a marker spacing off, more than
                        // 5 px; the prediction's own spread adds to that.
                        let cd = (-0.5 * (dd / (sigma[k] + 5.0)).powi(2)).exp();
                        let conf = cm * cd * if shared { 0.85 } else { 1.0 };
                        TrackedPoint {
                            px: c,
                            confidence: conf.clamp(0.0, 1.0),
                            predicted: false,
                        }
                    }
                    None => TrackedPoint {
                        px: pred[k],
                        confidence: 0.0,
                        predicted: true,
                    },
                })
                .collect();
            // A lost pelvis marker from the other two: the cluster is rigid.
            let seen: Vec<usize> = (0..3).filter(|&i| meas[PELVIS[i]].is_some()).collect();
            if seen.len() == 2 {
                let q: Vec<[f64; 2]> = seen.iter().map(|&i| pelvis_template[i]).collect();
                let p: Vec<[f64; 2]> = seen.iter().map(|&i| pts[PELVIS[i]].px).collect();
                let (cq, cp, [c, sn]) = rigid_fit(&q, &p);
                let i = (0..3).find(|i| !seen.contains(i)).unwrap_or(0);
                let t = pelvis_template[i];
                let (x, y) = (t[0] - cq[0], t[1] - cq[1]);
                let conf = 0.8
                    * pts[PELVIS[seen[0]]]
                        .confidence
                        .min(pts[PELVIS[seen[1]]].confidence);
                pts[PELVIS[i]] = TrackedPoint {
                    px: [cp[0] + c * x - sn * y, cp[1] + sn * x + c * y],
                    confidence: conf,
                    predicted: false,
                };
            }
            // Chain markers still missing: from the hip outwards by the
            // rigid links, on blobs the rest of the body did not take.
            let mut cand_of: Vec<Option<usize>> = meas
                .iter()
                .map(|m| m.and_then(|m| cands.iter().position(|c| c.centre == m.0)))
                .collect();
            let mut used = vec![false; cands.len()];
            for c in cand_of.iter().flatten() {
                used[*c] = true;
            }
            let mut placed_now = [false; MARKED.len()];
            for chain in [&LEG_CHAIN[..], &ARM_CHAIN[..]] {
                let known: Vec<Option<[f64; 2]>> = pts
                    .iter()
                    .map(|p| (!p.predicted && p.px[0].is_finite()).then_some(p.px))
                    .collect();
                let leg = chain[0].0 == 2;
                let (h, sh) = (pts[3], pts[6]);
                let axis = if leg && h.px[0].is_finite() && sh.px[0].is_finite() {
                    let (dx, dy) = (sh.px[0] - h.px[0], sh.px[1] - h.px[1]);
                    let n = dx.hypot(dy).max(1e-9);
                    [-dx / n, -dy / n]
                } else if leg {
                    [-head[0], -head[1]]
                } else {
                    head
                };
                let tail = place_chain(
                    chain, &cands, &used, &cand_of, &known, axis, &links, &pred, &sigma,
                );
                for &(m, _) in &tail {
                    if let Some(old) = cand_of[m] {
                        used[old] = false;
                    }
                }
                for (m, c) in tail {
                    cand_of[m] = c;
                    match c {
                        Some(c) => {
                            used[c] = true;
                            let was = meas[m].map(|x| x.0);
                            let r = cands[c].mass / expected;
                            // Found by structure, not by motion: a little
                            // less sure.
                            let conf = 0.8 * r.min(1.0 / r).clamp(0.0, 1.0).sqrt();
                            meas[m] = Some((cands[c].centre, cands[c].mass, cands[c].shared));
                            if was != Some(cands[c].centre) {
                                pts[m] = TrackedPoint {
                                    px: cands[c].centre,
                                    confidence: conf,
                                    predicted: false,
                                };
                                placed_now[m] = true;
                                reacquired += 1;
                            }
                        }
                        None => {
                            meas[m] = None;
                            pts[m] = TrackedPoint {
                                px: pred[m],
                                confidence: 0.0,
                                predicted: true,
                            };
                        }
                    }
                }
            }
            // A coasted leg marker keeps its segment's length from its parent.
            for &(child, parent) in &LEG {
                let (pc, pp) = (pts[child], pts[parent]);
                if pc.predicted && pc.px[0].is_finite() && pp.px[0].is_finite() {
                    let li = LINKS
                        .iter()
                        .position(|&l| l == (child, parent))
                        .expect("leg links are links");
                    let d = d2(pc.px, pp.px).sqrt();
                    if d > 1e-6 {
                        let k = links[li] / d;
                        pts[child].px = [
                            pp.px[0] + k * (pc.px[0] - pp.px[0]),
                            pp.px[1] + k * (pc.px[1] - pp.px[1]),
                        ];
                    }
                }
            }
            for (k, l) in MARKED.iter().enumerate() {
                frames[f].points[l.index()] = pts[k];
                if pts[k].px[0].is_finite() {
                    if let Some((c, _, _)) = meas[k]
                        && pred[k][0].is_finite()
                        && !placed_now[k]
                    {
                        tracks[k].learn(d2(c, pred[k]).sqrt(), s.gate_px);
                    }
                    tracks[k].push(pts[k].px, !pts[k].predicted);
                } else {
                    tracks[k].misses += 1;
                }
            }
        }
    };
    run(Box::new(f0..nf), &mut frames);
    run(Box::new((0..f0).rev()), &mut frames);
    // The elbow on the shoulder–wrist line.
    let (sh, el, wr) = (
        Landmark::Shoulder.index(),
        Landmark::Elbow.index(),
        Landmark::Wrist.index(),
    );
    for f in &mut frames {
        let (a, b) = (f.points[sh], f.points[wr]);
        let r = s.elbow_ratio;
        f.points[el] = TrackedPoint {
            px: [
                a.px[0] + r * (b.px[0] - a.px[0]),
                a.px[1] + r * (b.px[1] - a.px[1]),
            ],
            confidence: a.confidence.min(b.confidence),
            predicted: a.predicted || b.predicted,
        };
    }
    let lost = frames
        .iter()
        .flat_map(|f| MARKED.iter().map(move |l| f.points[l.index()].predicted))
        .filter(|&p| p)
        .count();
    if lost > 0 {
        notes.push(format!(
            "{lost} marker positions were not seen: they are gaps (their prediction is kept for review at zero confidence)"
        ));
    }
    if reacquired > 0 {
        notes.push(format!(
            "{reacquired} marker positions were found again from the body's segment lengths"
        ));
    }
    if restarts > 0 {
        notes.push(format!(
            "the hip markers were lost and the body order read again {restarts} times"
        ));
    }
    let quality = TrackingQuality::of(&frames, &dropped_before, frames_dropped, reacquired);
    TrackResult {
        frames,
        init_frame: Some(f0),
        head_right: right,
        marker_mass_px: expected,
        notes,
        quality,
    }
}

/// Detects and tracks a sequence of frames (any source of images).
pub fn track_images<I, E>(images: I, s: &TrackerSettings) -> Result<TrackResult, E>
where
    I: IntoIterator<Item = Result<RgbImage, E>>,
{
    let mut det = Vec::new();
    for img in images {
        det.push(detect(&img?, s));
    }
    Ok(track(&det, s))
}

/// Renders one frame of the virtual swimmer as the synthetic camera does
/// (the frame period ends at `end_s`; exposure and blur as `rs` says;
/// sensor noise; not interlaced), for tests and benchmarks. Returns the
/// instant the true positions belong to: mid-exposure.
pub fn render_exposure(
    sw: &crate::sim::swimmer::VirtualSwimmer,
    end_s: f64,
    fps: f64,
    rs: &crate::video::render::RenderSettings,
    rng: &mut crate::sim::rng::Rng,
    scratch: &mut crate::video::render::ExposureScratch,
    out: &mut RgbImage,
) -> f64 {
    use crate::video::render;
    let (a, b) = render::exposure_window(end_s, 1.0 / fps, rs);
    render::render_exposure(sw, a, b, 0.0, rs, scratch, out);
    render::add_noise(out, rs.noise_sd, rng);
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    use crate::video::render::{RenderSettings, render, view_at};

    /// Sharp frames: every marker within 0.5 px and confident.
    #[test]
    fn markers_are_found_where_the_truth_says() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let rs = RenderSettings::default();
        let mut img = RgbImage::new(rs.width, rs.height);
        let mut dets = Vec::new();
        let mut truth = Vec::new();
        for k in 0..20 {
            let t = 1.0 + k as f64 * 0.02;
            render(&sw, t, 0.0, &rs, &mut img);
            dets.push(detect(&img, &TrackerSettings::default()));
            let v = view_at(&sw, t, &rs);
            truth.push(sw.pose(t).points.map(|p| v.to_px(p, &rs)));
        }
        let tr = track(&dets, &TrackerSettings::default());
        assert!(tr.head_right);
        let (mut worst, mut worst_at, mut sq, mut n) = (0.0_f64, None, 0.0, 0);
        for (k, (f, t)) in tr.frames.iter().zip(&truth).enumerate() {
            for l in MARKED {
                let e = d2(f.points[l.index()].px, t[l.index()]).sqrt();
                if e > worst {
                    (worst, worst_at) = (e, Some((k, l)));
                }
                sq += e * e;
                n += 1;
                assert!(
                    k < 3 || f.points[l.index()].confidence > 0.5,
                    "{l:?} {:?} truth {:?}",
                    f.points[l.index()],
                    t[l.index()]
                );
            }
        }
        // Sharp markers: sub-pixel centroids. A marker whose disc touches
        // the suit's edge or a neighbour loses a little symmetry, hence the
        // worst case is allowed 1 px while the RMS must stay well under.
        let rms = (sq / n as f64).sqrt();
        println!("sharp markers: RMS {rms:.3} px, worst {worst:.3} px at {worst_at:?}");
        assert!(rms < 0.3, "{rms}");
        assert!(worst < 1.0, "{worst} at {worst_at:?}");
    }

    #[test]
    fn blank_frames_give_nothing_not_a_panic() {
        let dets = vec![detect(&RgbImage::new(64, 48), &TrackerSettings::default()); 3];
        let tr = track(&dets, &TrackerSettings::default());
        assert!(tr.init_frame.is_none());
        assert!(tr.frames[0].points[0].px[0].is_nan());
        let _ = detect(&RgbImage::new(2, 2), &TrackerSettings::default());
    }
}
#[cfg(test)]
mod debug {
    use super::*;
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    use crate::video::render::{RenderSettings, view_at};
    #[test]
    #[ignore]
    fn dump_blobs() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let rs = RenderSettings {
            motion_blur: true,
            noise_sd: 2.0,
            ..Default::default()
        };
        let mut img = RgbImage::new(rs.width, rs.height);
        let mut rng = crate::sim::rng::Rng::new(3);
        let mut sc = Default::default();
        let mut dets = Vec::new();
        let mut truths = Vec::new();
        for k in 0..12 {
            let end = 0.7 + (k + 1) as f64 / 50.0;
            let t = render_exposure(&sw, end, 50.0, &rs, &mut rng, &mut sc, &mut img);
            let img = RgbImage::decode_jpeg(&img.encode_jpeg(85).unwrap()).unwrap();
            let d = detect(&img, &TrackerSettings::default());
            let v = view_at(&sw, t, &rs);
            println!("frame {k} bbox {:?} blobs {}", d.bbox, d.blobs.len());
            let tr: Vec<[f64; 2]> = MARKED
                .iter()
                .map(|l| v.to_px(sw.pose(t).get(*l), &rs))
                .collect();
            for (l, p) in MARKED.iter().zip(&tr) {
                println!("  truth {:?} {:.1?}", l, p);
            }
            for b in &d.blobs {
                println!(
                    "  blob {:.1?} mass {:.1} n {}",
                    b.centre,
                    b.mass,
                    b.pixels.len()
                );
            }
            dets.push(d);
            truths.push(tr);
        }
        let r = track(&dets, &TrackerSettings::default());
        println!("init {:?} right {}", r.init_frame, r.head_right);
        for (k, f) in r.frames.iter().enumerate() {
            for (j, l) in MARKED.iter().enumerate() {
                let p = f.points[l.index()];
                println!(
                    "  f{k} {:?} {:.1?} c {:.2} pred {} err {:.2}",
                    l,
                    p.px,
                    p.confidence,
                    p.predicted,
                    d2(p.px, truths[k][j]).sqrt()
                );
            }
        }
    }
}
#[cfg(test)]
mod motion_dump {
    use super::*;
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    use crate::video::render::{RenderSettings, view_at};
    /// Figures only: image speeds and spacing of the markers on t1
    /// (`cargo test --lib dump_marker_motion -- --ignored --nocapture`).
    #[test]
    #[ignore]
    fn dump_marker_motion() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let rs = RenderSettings::default();
        let at = |t: f64| {
            let v = view_at(&sw, t, &rs);
            sw.pose(t).points.map(|p| v.to_px(p, &rs))
        };
        let mut vmax = [0.0f64; 10];
        let mut dmin = [[f64::INFINITY; 10]; 10];
        for k in 0..400 {
            let t = 1.0 + k as f64 * 0.005;
            let (a, b) = (at(t), at(t + 0.02));
            for l in 0..10 {
                vmax[l] = vmax[l].max(d2(a[l], b[l]).sqrt());
                for m in 0..10 {
                    dmin[l][m] = dmin[l][m].min(d2(a[l], a[m]).sqrt());
                }
            }
        }
        for l in MARKED {
            let i = l.index();
            let near = MARKED
                .iter()
                .filter(|m| **m != l)
                .map(|m| (dmin[i][m.index()], m.name()))
                .fold((f64::INFINITY, ""), |a, b| if b.0 < a.0 { b } else { a });
            println!(
                "{:<13} max {:.1} px/frame, nearest {} at {:.1} px",
                l.name(),
                vmax[i],
                near.1,
                near.0
            );
        }
    }
}
#[cfg(test)]
mod fraction_dump {
    use super::*;
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    use crate::video::render::{RenderSettings, view_at};
    /// Diagnostic only: blobs and the marker/suit fractions (percent) around
    /// one landmark of the blurred t1 film (`DUMP_SEED`, `DUMP_FROM`,
    /// `DUMP_TO`, `DUMP_LANDMARK` as an index into `Landmark::ALL`).
    #[test]
    #[ignore]
    fn dump_fractions() {
        let env = |k: &str, d: usize| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let seed = env("DUMP_SEED", 1) as u64;
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, seed));
        let rs = RenderSettings {
            motion_blur: true,
            noise_sd: 2.0,
            ..Default::default()
        };
        let mut rng = crate::sim::rng::Rng::new(seed ^ 0xF11);
        let mut img = RgbImage::new(rs.width, rs.height);
        let mut sc = Default::default();
        let env = |k: &str, d: usize| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let (from, to, li) = (
            env("DUMP_FROM", 11),
            env("DUMP_TO", 16),
            env("DUMP_LANDMARK", 0),
        );
        for k in 0..to {
            let end = 0.7 + (k + 1) as f64 / 50.0;
            let t = render_exposure(&sw, end, 50.0, &rs, &mut rng, &mut sc, &mut img);
            if k < from {
                continue;
            }
            let dec = RgbImage::decode_jpeg(&img.encode_jpeg(85).unwrap()).unwrap();
            let v = view_at(&sw, t, &rs);
            let lm = Landmark::ALL[li];
            let toe = v.to_px(sw.pose(t).get(lm), &rs);
            let t0 = v.to_px(sw.pose(t - 0.01).get(lm), &rs);
            let t1 = v.to_px(sw.pose(t + 0.01).get(lm), &rs);
            println!("frame {k} toe {toe:.1?} from {t0:.1?} to {t1:.1?}");
            for (seed, grow) in [(0.28, 0.27)] {
                let ts = TrackerSettings {
                    seed_fraction: seed,
                    grow_fraction: grow,
                    ..Default::default()
                };
                let d = detect(&dec, &ts);
                for b in &d.blobs {
                    if d2(b.centre, toe).sqrt() < 45.0 {
                        println!(
                            "  {seed}/{grow}: blob {:.2?} mass {:.1} n {} err {:.2}",
                            b.centre,
                            b.mass,
                            b.pixels.len(),
                            d2(b.centre, toe).sqrt()
                        );
                    }
                }
            }
            let (d, fr) = detect_with_fractions(&dec, &TrackerSettings::default());
            let fr = fr.unwrap();
            println!(
                "  bbox {:?} roi x0 {} y0 {} w {} h {}",
                d.bbox, fr.x0, fr.y0, fr.w, fr.h
            );
            let mut grid = String::new();
            for dy in -14i32..=14 {
                for dx in -8i32..=8 {
                    let (x, y) = ((toe[0] as i32 + dx) as usize, (toe[1] as i32 + dy) as usize);
                    let (m, su) = fr.at(x, y).unwrap_or((f32::NAN, f32::NAN));
                    grid.push_str(&format!("{:4.0}/{:<3.0}", 100.0 * m, 100.0 * su));
                }
                grid.push('\n');
            }
            println!("{grid}");
        }
    }
}
