//! Blob detection on one frame: the suit's silhouette, the water's colour,
//! each pixel unmixed into marker, suit and water, blobs and their flanks.

use super::TrackerSettings;
use crate::protocol::image::RgbImage;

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
pub(super) fn blob_shape(pixels: &[(u16, u16, f32)]) -> ([f64; 2], f64, f64) {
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

pub(super) fn is_suit(p: &[u8], suit: [f32; 3]) -> bool {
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
    let Some(sil) = silhouette(img, s.suit_rgb) else {
        return (det, None);
    };
    det.bbox = Some(sil.bbox);
    det.silhouette_px = sil.pixels;
    det.silhouette_centre = Some(sil.centre);
    let roi = Region::around(sil.bbox, s.roi_margin_px, w, h);
    let water = water_colours(img, &roi);
    let (frac, suit) = unmix(img, &roi, &water, s);
    let mut seen = vec![false; roi.w * roi.h];
    det.blobs = grow_blobs(&frac, &suit, &roi, s, &mut seen);
    add_flanks(&mut det.blobs, &frac, &seen, &roi, s);
    place_centres(&mut det.blobs);
    let f = Fractions {
        x0: roi.x0,
        y0: roi.y0,
        w: roi.w,
        h: roi.h,
        marker: frac,
        suit,
    };
    (det, Some(f))
}

/// The suit-coloured pixels of a frame.
struct Silhouette {
    /// `[u0, v0, u1, v1]`, inclusive.
    bbox: [usize; 4],
    pixels: usize,
    centre: [f64; 2],
}

/// Step 1: the silhouette, from the suit colour (`None` under 20 pixels).
fn silhouette(img: &RgbImage, suit_rgb: [f32; 3]) -> Option<Silhouette> {
    let (w, h) = (img.width, img.height);
    let (mut u0, mut v0, mut u1, mut v1) = (usize::MAX, usize::MAX, 0, 0);
    let (mut n, mut su, mut sv) = (0usize, 0.0f64, 0.0f64);
    for y in 0..h {
        let row = &img.data[y * w * 3..(y + 1) * w * 3];
        let mut row_n = 0usize;
        for (x, p) in row.chunks_exact(3).enumerate() {
            if is_suit(p, suit_rgb) {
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
    (n >= 20).then(|| Silhouette {
        bbox: [u0, v0, u1, v1],
        pixels: n,
        centre: [su / n as f64 + 0.5, sv / n as f64 + 0.5],
    })
}

/// The search region: the silhouette's box widened by the margin, clipped
/// to the frame (`x0..=x1`, `y0..=y1`; `w × h` pixels).
struct Region {
    x0: usize,
    y0: usize,
    x1: usize,
    w: usize,
    h: usize,
}

impl Region {
    fn around(bbox: [usize; 4], margin: usize, width: usize, height: usize) -> Self {
        let [u0, v0, u1, v1] = bbox;
        let (x0, y0) = (u0.saturating_sub(margin), v0.saturating_sub(margin));
        let (x1, y1) = ((u1 + margin).min(width - 1), (v1 + margin).min(height - 1));
        Self {
            x0,
            y0,
            x1,
            w: x1 - x0 + 1,
            h: y1 - y0 + 1,
        }
    }
}

/// Step 2: the water's colour per row of the region, from columns outside
/// the box (the median of the blue samples); rows without samples take the
/// nearest row that has some, else a typical pool blue.
fn water_colours(img: &RgbImage, roi: &Region) -> Vec<[f32; 3]> {
    let w = img.width;
    let (rx0, ry0, rx1, rh) = (roi.x0, roi.y0, roi.x1, roi.h);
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
    let fallback = [30.0f32, 90.0, 160.0];
    let known: Vec<usize> = (0..rh).filter(|&i| water[i].is_some()).collect();
    (0..rh)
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
        .collect()
}

/// Step 3: marker and suit fractions of every pixel in the region: the
/// pixel as a mix m·M + s·S + w·W with m + s + w = 1, least squares over
/// the three channels (the marker is nearly black, so without the sum
/// constraint any darker water would read as marker). Darker water (tile
/// grout: 0.8 W) still reads as m ≈ 0.22, which the grow level stays above.
/// Returns (marker, suit), row-major over the region.
fn unmix(
    img: &RgbImage,
    roi: &Region,
    water: &[[f32; 3]],
    s: &TrackerSettings,
) -> (Vec<f32>, Vec<f32>) {
    let w = img.width;
    let (rx0, ry0, rx1, rw, rh) = (roi.x0, roi.y0, roi.x1, roi.w, roi.h);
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
        // Rows of (AᵀA)⁻¹Aᵀ: a closed-form 2×2 per row of pixels, in f32
        // inside the per-pixel loop (the hot loop of the detection).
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
    (frac, suit)
}

/// The 8 neighbours of region index `i` that lie inside the region.
fn neighbours(i: usize, rw: usize, rh: usize) -> impl Iterator<Item = usize> {
    let (x, y) = ((i % rw) as i64, (i / rw) as i64);
    (-1i64..=1)
        .flat_map(move |dy| (-1i64..=1).map(move |dx| (x + dx, y + dy)))
        .filter(move |&(nx, ny)| nx >= 0 && ny >= 0 && nx < rw as i64 && ny < rh as i64)
        .map(move |(nx, ny)| ny as usize * rw + nx as usize)
}

/// Step 4: blobs, seeds flood-filled into the grow level (8-connected);
/// marks the pixels taken in `seen`. A blob counts if it has some mass, is
/// not huge and sits on the suit.
fn grow_blobs(
    frac: &[f32],
    suit: &[f32],
    roi: &Region,
    s: &TrackerSettings,
    seen: &mut [bool],
) -> Vec<Blob> {
    let (rx0, ry0, rw, rh) = (roi.x0, roi.y0, roi.w, roi.h);
    let mut blobs = Vec::new();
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
            for j in neighbours(i, rw, rh) {
                if !seen[j] && frac[j] >= s.grow_fraction {
                    seen[j] = true;
                    stack.push(j);
                }
            }
            if blob.pixels.len() > 20_000 {
                break;
            }
        }
        stack.clear();
        if blob.mass > 2.0 && blob.pixels.len() < 20_000 && on_suit(&blob, frac, suit, roi, s) {
            blob.centre = [mu / blob.mass, mv / blob.mass];
            blobs.push(blob);
        }
    }
    blobs
}

/// The ring just outside the blob must be mostly suit: a marker sits on the
/// suit; grout lines and the lane line sit in water.
fn on_suit(b: &Blob, frac: &[f32], suit: &[f32], roi: &Region, s: &TrackerSettings) -> bool {
    let (rx0, ry0, rw, rh) = (roi.x0, roi.y0, roi.w, roi.h);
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
}

/// Step 5: flanks. A smeared marker's edges fall below the grow level (a
/// marker moving three diameters in the exposure peaks at a third), and
/// cutting them off biases the centroid towards where the smear is widest.
/// Each blob takes the faint pixels within `flank_px` steps of it, nearest
/// blob first; so few steps that a grout line, as dark as a faint smear,
/// adds only a stub.
fn add_flanks(blobs: &mut [Blob], frac: &[f32], seen: &[bool], roi: &Region, s: &TrackerSettings) {
    let (rx0, ry0, rw, rh) = (roi.x0, roi.y0, roi.w, roi.h);
    let mut owner = vec![u32::MAX; rw * rh];
    let mut front: Vec<(usize, u32)> = Vec::new();
    for (b, blob) in blobs.iter().enumerate() {
        for &(x, y, _) in &blob.pixels {
            let i = (y as usize - ry0) * rw + (x as usize - rx0);
            owner[i] = b as u32;
            front.push((i, b as u32));
        }
    }
    for _ in 0..s.flank_px {
        let mut next = Vec::new();
        for &(i, b) in &front {
            for j in neighbours(i, rw, rh) {
                if owner[j] == u32::MAX && !seen[j] && frac[j] >= s.flank_fraction {
                    owner[j] = b;
                    next.push((j, b));
                }
            }
        }
        for &(j, b) in &next {
            let blob = &mut blobs[b as usize];
            let w = frac[j].min(1.0);
            blob.pixels
                .push(((rx0 + j % rw) as u16, (ry0 + j / rw) as u16, w));
        }
        front = next;
    }
}

/// Step 6: each blob's centre, mass and width from all its pixels. A sharp
/// marker (a solid core) is placed by its core alone: where it overhangs
/// the suit's edge (toe and finger tips) the JPEG slivers along the edge
/// join it at a third of its darkness and would pull the centroid by
/// 2–5 px. A smear has no solid core and keeps its flanks.
fn place_centres(blobs: &mut [Blob]) {
    for blob in blobs {
        (blob.centre, blob.mass, blob.minor_sd_px) = blob_shape(&blob.pixels);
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
}
