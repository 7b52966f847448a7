//! Drawings and measurements on a run's video, saved with the run in
//! `annotations.json` (written atomically): lines (length in pixels, and in
//! metres once a scale is known), angles (three points, degrees),
//! stopwatches (on the run's time from its start), the marker trajectories
//! toggle, and the clip's in and out points. Points are image pixels (x
//! right, y down, the frame's top-left corner at 0,0), so they stay put
//! whatever the screen does with the picture.
//!
//! The tracked markers' paths come from the run's solve (`kinematics.csv`,
//! metres, turned back into pixels with the solve's `px_per_m`) or, failing
//! that, from the digitiser's `digitised.csv` (pixels).

use crate::body::points::{PointSeries, Units};
use crate::files::StoreError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const ANNOTATIONS_FILE: &str = "annotations.json";
pub const ANNOTATIONS_SCHEMA: &str = "poolside.annotations";
pub const ANNOTATIONS_VERSION: u32 = 1;
/// The solver's points (metres) in a run folder.
pub const KINEMATICS_FILE: &str = "kinematics.csv";
/// The digitiser's points (pixels); the name the digitiser saves under.
pub const DIGITISED_FILE: &str = "digitised.csv";

/// An image point, pixels.
pub type Px = [f64; 2];

/// Distance between two image points, pixels.
pub fn length_px(a: Px, b: Px) -> f64 {
    (b[0] - a[0]).hypot(b[1] - a[1])
}

/// The angle at `vertex` between the rays to `a` and `b`, degrees in
/// 0–180; None when a ray has no length.
pub fn angle_deg(a: Px, vertex: Px, b: Px) -> Option<f64> {
    let (u, v) = (
        [a[0] - vertex[0], a[1] - vertex[1]],
        [b[0] - vertex[0], b[1] - vertex[1]],
    );
    let (nu, nv) = (u[0].hypot(u[1]), v[0].hypot(v[1]));
    if !(nu > 0.0 && nv > 0.0) {
        return None;
    }
    // atan2 of cross and dot keeps precision near 0 and 180 degrees.
    let cross = u[0] * v[1] - u[1] * v[0];
    let dot = u[0] * v[0] + u[1] * v[1];
    Some(cross.abs().atan2(dot).to_degrees())
}

/// A reference line of known length (e.g. between two 1 m pool marks).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScaleRef {
    pub a: Px,
    pub b: Px,
    pub length_m: f64,
}

impl ScaleRef {
    pub fn px_per_m(&self) -> Option<f64> {
        let s = length_px(self.a, self.b) / self.length_m;
        (s.is_finite() && s > 0.0).then_some(s)
    }
}

/// What is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    Line {
        a: Px,
        b: Px,
    },
    Angle {
        a: Px,
        vertex: Px,
        b: Px,
    },
    /// Times from the run's start; running while `stop_s` is None.
    Stopwatch {
        at: Px,
        start_s: f64,
        stop_s: Option<f64>,
    },
}

/// A time span on the run's time from its start, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Span {
    pub from_s: f64,
    pub to_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Annotation {
    pub shape: Shape,
    /// Shown only in this span; None: always.
    #[serde(default)]
    pub span: Option<Span>,
}

impl Annotation {
    pub fn visible_at(&self, t_s: f64) -> bool {
        self.span
            .is_none_or(|s| t_s >= s.from_s - 1e-9 && t_s <= s.to_s + 1e-9)
    }

    /// The measurement as text: "123.4 px (0.987 m)", "42.0°", "1.234 s".
    pub fn measure_text(&self, t_s: f64, px_per_m: Option<f64>) -> String {
        match self.shape {
            Shape::Line { a, b } => {
                let l = length_px(a, b);
                match px_per_m {
                    Some(s) => format!("{l:.1} px ({:.3} m)", l / s),
                    None => format!("{l:.1} px"),
                }
            }
            Shape::Angle { a, vertex, b } => match angle_deg(a, vertex, b) {
                Some(d) => format!("{d:.1}°"),
                None => "—°".into(),
            },
            Shape::Stopwatch {
                start_s, stop_s, ..
            } => {
                format!("{:.3} s", stopwatch_elapsed(start_s, stop_s, t_s))
            }
        }
    }
}

/// A stopwatch's reading at `t_s`: 0 before its start, frozen at its stop.
pub fn stopwatch_elapsed(start_s: f64, stop_s: Option<f64>, t_s: f64) -> f64 {
    let end = stop_s.map_or(t_s, |s| s.min(t_s));
    (end - start_s).max(0.0)
}

/// The marker trajectories: each marker's path over ±`window_frames`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Trajectories {
    pub shown: bool,
    pub window_frames: usize,
}

impl Default for Trajectories {
    fn default() -> Self {
        Self {
            shown: false,
            window_frames: 25,
        }
    }
}

/// The file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Annotations {
    pub schema: String,
    pub schema_version: u32,
    #[serde(default)]
    pub items: Vec<Annotation>,
    /// The user's reference line; without it the solve's scale is used.
    #[serde(default)]
    pub scale: Option<ScaleRef>,
    #[serde(default)]
    pub trajectories: Trajectories,
    /// The clip's in and out points, time from the run's start.
    #[serde(default)]
    pub in_s: Option<f64>,
    #[serde(default)]
    pub out_s: Option<f64>,
}

impl Default for Annotations {
    fn default() -> Self {
        Self {
            schema: ANNOTATIONS_SCHEMA.into(),
            schema_version: ANNOTATIONS_VERSION,
            items: Vec::new(),
            scale: None,
            trajectories: Trajectories::default(),
            in_s: None,
            out_s: None,
        }
    }
}

fn finite(p: Px) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

impl Annotations {
    pub fn path(run_dir: &Path) -> PathBuf {
        run_dir.join(ANNOTATIONS_FILE)
    }

    /// Reads the run's annotations; a run without the file has none. A
    /// damaged or invalid file is an error naming it.
    pub fn read(run_dir: &Path) -> Result<Self, StoreError> {
        let path = Self::path(run_dir);
        if !path.exists() {
            return Ok(Self::default());
        }
        let a: Self = crate::files::read_json(
            &path,
            ANNOTATIONS_SCHEMA,
            ANNOTATIONS_VERSION,
            "annotations file",
        )?;
        a.check()
            .map_err(|m| StoreError::Invalid(format!("{}: {m}", path.display())))?;
        Ok(a)
    }

    pub fn write(&self, run_dir: &Path) -> Result<(), StoreError> {
        crate::files::write_json_atomic(&Self::path(run_dir), self)
    }

    /// What JSON's types let through but a drawing cannot be.
    pub fn check(&self) -> Result<(), String> {
        for (i, it) in self.items.iter().enumerate() {
            let ok = match it.shape {
                Shape::Line { a, b } => finite(a) && finite(b),
                Shape::Angle { a, vertex, b } => finite(a) && finite(vertex) && finite(b),
                Shape::Stopwatch {
                    at,
                    start_s,
                    stop_s,
                } => {
                    finite(at)
                        && start_s.is_finite()
                        && stop_s.is_none_or(|s| s.is_finite() && s >= start_s)
                }
            };
            if !ok {
                return Err(format!("annotation {} has a bad point or time", i + 1));
            }
            if let Some(s) = it.span
                && !(s.from_s.is_finite() && s.to_s.is_finite() && s.from_s <= s.to_s)
            {
                return Err(format!(
                    "annotation {}: its time span {}–{} s is not a span",
                    i + 1,
                    s.from_s,
                    s.to_s
                ));
            }
        }
        if let Some(s) = &self.scale
            && s.px_per_m().is_none()
        {
            return Err(format!(
                "the scale line ({} m) gives no pixels per metre",
                s.length_m
            ));
        }
        if let (Some(a), Some(b)) = (self.in_s, self.out_s)
            && !(a.is_finite() && b.is_finite() && a < b)
        {
            return Err(format!("in point {a} s is not before out point {b} s"));
        }
        Ok(())
    }

    /// Pixels per metre: the user's reference line, else `fallback` (the
    /// solve's scale).
    pub fn px_per_m(&self, fallback: Option<f64>) -> Option<f64> {
        self.scale
            .and_then(|s| s.px_per_m())
            .or(fallback.filter(|s| s.is_finite() && *s > 0.0))
    }

    /// The in and out points when both are set and in order.
    pub fn in_out(&self) -> Option<(f64, f64)> {
        match (self.in_s, self.out_s) {
            (Some(a), Some(b)) if a < b => Some((a, b)),
            _ => None,
        }
    }
}

/// The tracked markers of a run in image pixels, per frame time (session
/// clock, as the solver timed the frames). None when the run has neither
/// a solve's points with their scale nor digitised points.
pub fn marker_tracks(run_dir: &Path) -> Result<Option<PointSeries>, String> {
    let kin = run_dir.join(KINEMATICS_FILE);
    if kin.exists() {
        let s = PointSeries::read_csv(&kin).map_err(|e| e.to_string())?;
        let scale = super::results::Results::read(run_dir)
            .ok()
            .and_then(|r| r.px_per_m);
        match (s.units, scale) {
            (Units::Pixels { .. }, _) => return Ok(Some(s)),
            (Units::Metres, Some(k)) if k.is_finite() && k > 0.0 => {
                return Ok(Some(metres_to_pixels(s, k)));
            }
            // Metres without a pixel scale: cannot be drawn on the frame.
            _ => {}
        }
    }
    let dig = run_dir.join(DIGITISED_FILE);
    if dig.exists() {
        let d = crate::model::digitise::Digitisation::parse_csv(
            &std::fs::read_to_string(&dig).map_err(|e| format!("{}: {e}", dig.display()))?,
        )
        .map_err(|e| format!("{}: {e}", dig.display()))?;
        return Ok(Some(d.series));
    }
    Ok(None)
}

/// Undoes `PointSeries::to_metres`: x = ±u/s (mirrored when the head is
/// towards −u), z = −v/s. Pixels are never negative, so u = |x|·s.
fn metres_to_pixels(mut s: PointSeries, px_per_m: f64) -> PointSeries {
    for p in s.points.iter_mut().flat_map(|f| f.iter_mut()) {
        *p = [p[0].abs() * px_per_m, -p[1] * px_per_m];
    }
    s.units = Units::Pixels {
        px_per_m: Some(px_per_m),
    };
    s
}

/// One marker's path over frames `[frame − window, frame + window]` of
/// `tracks`, the frame being the one nearest `t_s`; missing points break
/// the path into pieces.
pub fn trajectory(tracks: &PointSeries, landmark: usize, t_s: f64, window: usize) -> Vec<Vec<Px>> {
    let n = tracks.frames();
    if n == 0 || !t_s.is_finite() {
        return Vec::new();
    }
    let i = tracks.t_s.partition_point(|&t| t < t_s).min(n - 1);
    let i = if i > 0 && (tracks.t_s[i - 1] - t_s).abs() <= (tracks.t_s[i] - t_s).abs() {
        i - 1
    } else {
        i
    };
    let mut out: Vec<Vec<Px>> = vec![Vec::new()];
    for f in i.saturating_sub(window)..(i + window + 1).min(n) {
        let p = tracks.points[f][landmark];
        if finite(p) {
            if let Some(l) = out.last_mut() {
                l.push(p);
            }
        } else if out.last().is_some_and(|l| !l.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|l| !l.is_empty());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("poolside-ann-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn angles_of_known_points() {
        // Exact in binary: right angle, straight line, 45 and 135 degrees.
        let tol = 1e-9;
        let o = [10.0, 10.0];
        assert!((angle_deg([20.0, 10.0], o, [10.0, 0.0]).unwrap() - 90.0).abs() < tol);
        assert!((angle_deg([20.0, 10.0], o, [0.0, 10.0]).unwrap() - 180.0).abs() < tol);
        assert!((angle_deg([20.0, 10.0], o, [20.0, 20.0]).unwrap() - 45.0).abs() < tol);
        assert!((angle_deg([20.0, 10.0], o, [0.0, 0.0]).unwrap() - 135.0).abs() < tol);
        // 60 degrees: the sides of an equilateral triangle.
        let h = 3f64.sqrt() / 2.0;
        let a = angle_deg([1.0, 0.0], [0.0, 0.0], [0.5, h]).unwrap();
        assert!((a - 60.0).abs() < 1e-9, "{a}");
        // The order of the outer points does not matter.
        assert_eq!(
            angle_deg([3.0, 1.0], [0.0, 0.0], [1.0, 4.0]),
            angle_deg([1.0, 4.0], [0.0, 0.0], [3.0, 1.0])
        );
        assert_eq!(angle_deg(o, o, [0.0, 0.0]), None);
    }

    #[test]
    fn lengths_scale_by_the_reference_line() {
        assert_eq!(length_px([0.0, 0.0], [3.0, 4.0]), 5.0);
        let mut ann = Annotations::default();
        assert_eq!(ann.px_per_m(None), None);
        // The solve's scale when there is no reference line.
        assert_eq!(ann.px_per_m(Some(50.0)), Some(50.0));
        // 1 m marks 200 px apart: 200 px/m, and it wins over the solve's.
        ann.scale = Some(ScaleRef {
            a: [100.0, 300.0],
            b: [300.0, 300.0],
            length_m: 1.0,
        });
        assert_eq!(ann.px_per_m(Some(50.0)), Some(200.0));
        let line = Annotation {
            shape: Shape::Line {
                a: [0.0, 0.0],
                b: [300.0, 400.0],
            },
            span: None,
        };
        assert_eq!(
            line.measure_text(0.0, ann.px_per_m(None)),
            "500.0 px (2.500 m)"
        );
        assert_eq!(line.measure_text(0.0, None), "500.0 px");
        let zero = ScaleRef {
            a: [1.0, 1.0],
            b: [1.0, 1.0],
            length_m: 1.0,
        };
        assert_eq!(zero.px_per_m(), None);
    }

    #[test]
    fn stopwatch_and_spans() {
        assert_eq!(stopwatch_elapsed(2.0, None, 1.0), 0.0);
        assert!((stopwatch_elapsed(2.0, None, 3.5) - 1.5).abs() < 1e-12);
        assert!((stopwatch_elapsed(2.0, Some(2.75), 9.0) - 0.75).abs() < 1e-12);
        let a = Annotation {
            shape: Shape::Stopwatch {
                at: [0.0, 0.0],
                start_s: 2.0,
                stop_s: Some(3.0),
            },
            span: Some(Span {
                from_s: 1.5,
                to_s: 3.5,
            }),
        };
        assert!(!a.visible_at(1.4));
        assert!(a.visible_at(2.0));
        assert!(!a.visible_at(3.6));
        assert_eq!(a.measure_text(2.5, None), "0.500 s");
    }

    #[test]
    fn the_file_round_trips() {
        let d = scratch("round");
        assert_eq!(Annotations::read(&d).unwrap(), Annotations::default());
        let mut a = Annotations::default();
        a.items.push(Annotation {
            shape: Shape::Line {
                a: [1.5, 2.25],
                b: [30.0, 40.0],
            },
            span: None,
        });
        a.items.push(Annotation {
            shape: Shape::Angle {
                a: [1.0, 0.0],
                vertex: [0.0, 0.0],
                b: [0.0, 1.0],
            },
            span: Some(Span {
                from_s: 1.0,
                to_s: 2.0,
            }),
        });
        a.items.push(Annotation {
            shape: Shape::Stopwatch {
                at: [5.0, 5.0],
                start_s: 0.5,
                stop_s: None,
            },
            span: None,
        });
        a.scale = Some(ScaleRef {
            a: [0.0, 0.0],
            b: [100.0, 0.0],
            length_m: 0.5,
        });
        a.trajectories = Trajectories {
            shown: true,
            window_frames: 10,
        };
        a.in_s = Some(1.25);
        a.out_s = Some(4.5);
        a.write(&d).unwrap();
        let text = std::fs::read_to_string(d.join(ANNOTATIONS_FILE)).unwrap();
        assert!(text.contains("\"kind\": \"angle\""), "{text}");
        assert_eq!(Annotations::read(&d).unwrap(), a);
        // Atomic: no temp file left beside it.
        let left: Vec<_> = std::fs::read_dir(&d).unwrap().collect();
        assert_eq!(left.len(), 1);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_malformed_file_is_an_error_naming_it() {
        let d = scratch("bad");
        let p = d.join(ANNOTATIONS_FILE);
        let cases = [
            ("{not json", "not valid JSON"),
            (
                r#"{"schema":"poolside.run","schema_version":1}"#,
                "expected",
            ),
            (
                r#"{"schema":"poolside.annotations","schema_version":1,"items":[{"shape":{"kind":"circle"}}]}"#,
                "not valid JSON",
            ),
            (
                r#"{"schema":"poolside.annotations","schema_version":1,"items":[{"shape":{"kind":"stopwatch","at":[0,0],"start_s":2,"stop_s":1}}]}"#,
                "annotation 1",
            ),
            (
                r#"{"schema":"poolside.annotations","schema_version":1,"in_s":3,"out_s":2}"#,
                "in point",
            ),
            (
                r#"{"schema":"poolside.annotations","schema_version":1,"scale":{"a":[0,0],"b":[0,0],"length_m":1}}"#,
                "scale line",
            ),
            (
                r#"{"schema":"poolside.annotations","schema_version":9}"#,
                "newer",
            ),
        ];
        for (text, want) in cases {
            std::fs::write(&p, text).unwrap();
            let e = Annotations::read(&d).unwrap_err().to_string();
            assert!(e.contains(want), "{text}: {e}");
            assert!(e.contains(ANNOTATIONS_FILE), "{text}: {e}");
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn trajectories_from_metres_come_back_to_pixels() {
        use crate::body::N_POINTS;
        let mut px = PointSeries::new(Units::Pixels {
            px_per_m: Some(250.0),
        });
        for f in 0..30 {
            let mut p = [[f64::NAN; 2]; N_POINTS];
            for (i, q) in p.iter_mut().enumerate() {
                *q = [100.0 + 10.0 * i as f64 + f as f64, 200.0 - 2.0 * f as f64];
            }
            if f == 12 {
                p[0] = [f64::NAN; 2];
            }
            px.push(10.0 + 0.02 * f as f64, p, [1.0; N_POINTS]);
        }
        // Toe left of fingertip: not mirrored.
        let back = metres_to_pixels(px.to_metres(None).unwrap(), 250.0);
        for (a, b) in px.points.iter().flatten().zip(back.points.iter().flatten()) {
            if a[0].is_finite() {
                assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
            }
        }
        // Frame 15 (t 10.3 s), ±5 frames: 11 points, the toe's split at 12.
        let t = trajectory(&back, 1, 10.3, 5);
        assert_eq!(t.len(), 1);
        assert_eq!(t[0].len(), 11);
        assert!((t[0][0][0] - (110.0 + 10.0)).abs() < 1e-9);
        let toe = trajectory(&back, 0, 10.3, 5);
        assert_eq!(toe.iter().map(Vec::len).collect::<Vec<_>>(), [2, 8]);
    }
}
