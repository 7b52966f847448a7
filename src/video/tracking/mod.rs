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
//! confidence per point; [`LOW_CONFIDENCE`](crate::body::points::LOW_CONFIDENCE)
//! flags a point for the digitiser.

//!
//! Files: this one holds the settings, the results and their quality, and
//! the entry points; `detection.rs` finds the blobs of one frame;
//! `assignment.rs` assigns one frame's blobs to the markers; `sequence.rs`
//! reads the body order off the first still frame and tracks frame by frame.

use crate::body::{Landmark, N_POINTS, PointSeries, Units};
use crate::protocol::image::RgbImage;
use serde::{Deserialize, Serialize};

mod assignment;
mod detection;
mod sequence;
#[cfg(test)]
mod tests;

pub use detection::{Blob, Detection, Fractions, detect, detect_with_fractions};
use sequence::track_inner;

use crate::body::MARKED;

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
    /// Missing or below [`LOW_CONFIDENCE`](crate::body::points::LOW_CONFIDENCE).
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
        let lc = crate::body::points::LOW_CONFIDENCE;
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
