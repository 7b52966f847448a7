//! Lighthill's large-amplitude elongated-body theory (Lighthill 1971, Proc R
//! Soc B 179:125), as used in the thesis §4.3 for the thrust and side forces
//! of underwater undulatory swimming. Derivation notes, conventions and the
//! validation figures are in `docs/lighthill.md`.
//!
//! The body is a midline `x(a, t), z(a, t)` in global coordinates, sampled at
//! `N` points ordered by the parametric distance `a` from the toes (`a = 0`,
//! the trailing edge) to the finger tips (`a = l`). Consecutive points bound
//! the `N − 1` strips of the thesis's strip model (Axz array, eq. 4.12).
//!
//! Conventions (see the docs for why):
//! - `τ` is the unit tangent of a strip, pointing from toes to head; the unit
//!   normal `n = (−τ_z, τ_x)` is `τ` turned +90°, so it points to `+z` for a
//!   horizontal body swimming in `+x`.
//! - The swimming direction is the way the head points (sign of the mean
//!   `x_head − x_toes`). A record swimming towards `−x` is mirrored to `+x`
//!   internally, so thrust is always positive forward and `Q` stays the
//!   global `z` component; normals are those of the mirrored body.
//! - All forces are those of the water on the body (Lighthill's reactive
//!   force), in newtons. The model is planar: the depth enters only through
//!   the added mass per unit length `m(a)`.

use std::f64::consts::PI;
use std::ops::Range;

use thiserror::Error;

use crate::analysis::quintic::{Interpolant, SplineKind};
use crate::analysis::spline::{CubicSpline, SplineError, SplinePoint, uniform_grid};

/// Fresh water at pool temperature, kg/m³.
pub const WATER_DENSITY_KG_M3: f64 = 1000.0;

/// Virtual (added) mass per unit length of a section of depth `s`, eq. 4.11:
/// `m = π ρ s² / 4`.
pub fn added_mass_kg_m(depth_m: f64, rho_kg_m3: f64) -> f64 {
    PI * rho_kg_m3 * depth_m * depth_m / 4.0
}

/// The midline of the body over time.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyMotion {
    /// Frame times, s; strictly increasing, need not be uniform; at least 4.
    pub t_s: Vec<f64>,
    /// Parametric distance of each point from the toes, m; strictly
    /// increasing; at least 3 points. The body should be (nearly)
    /// inextensible: strip lengths close to the `a` spacing.
    pub a_m: Vec<f64>,
    /// Horizontal (along the pool) coordinate, m, indexed `[frame][point]`.
    pub x_m: Vec<Vec<f64>>,
    /// Vertical coordinate, m, indexed `[frame][point]`.
    pub z_m: Vec<Vec<f64>>,
}

/// A body segment: the strips between points `first_point` and `last_point`
/// (inclusive), i.e. strips `first_point..last_point`. Adjacent segments
/// share their joint point; segments must not share strips.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub name: String,
    pub first_point: usize,
    pub last_point: usize,
}

impl Segment {
    pub fn new(name: &str, first_point: usize, last_point: usize) -> Self {
        Self {
            name: name.to_string(),
            first_point,
            last_point,
        }
    }

    pub fn strips(&self) -> Range<usize> {
        self.first_point..self.last_point
    }
}

/// Where the swimming speed `U` (for useful work and efficiency) comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum SwimSpeed {
    /// Constant: the record's mean of `dx/dt` over all body points (net
    /// forward displacement of the body over the record / its duration).
    BodyMean,
    /// Constant, given, m/s, positive forward.
    Constant { speed_m_s: f64 },
    /// Measured series (e.g. the tow-line encoder), m/s, positive forward;
    /// resampled onto the solver grid by a natural cubic spline; must cover
    /// the motion's time span.
    Measured { t_s: Vec<f64>, speed_m_s: Vec<f64> },
}

/// How the body's tangent at the toes (for the trailing-edge term) is taken.
/// The toes' velocity and tangent must belong to the same point: the first
/// strip's direction is the tangent half a strip up the body, a phase lag of
/// `k h / 2` that hardly moves the thrust but inflates the (small) wake energy
/// when the wave speed is close to the swimming speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TailTangent {
    /// `FourPoint` when strips 0–2 all lie on the tail segment (the segment
    /// holding strip 0; any strips when strip 0 is in no segment), otherwise
    /// `FirstStrip`.
    #[default]
    Auto,
    /// Slope at `a = 0` of the cubic through the first four points: third
    /// order for a smooth body, and exact for a straight tail segment of at
    /// least three strips. A body of only three points uses `FirstStrip`.
    FourPoint,
    /// Direction of the first strip: exact for a straight tail segment of
    /// any number of strips, first order for a smooth body.
    FirstStrip,
}

/// Weights `c_j` with `f'(d_0) ≈ Σ c_j f(d_j)`: the derivative at the first
/// node of the polynomial through all nodes (Lagrange form). Nodes distinct.
fn endpoint_derivative_weights(d: &[f64]) -> Vec<f64> {
    let x0 = d[0];
    (0..d.len())
        .map(|j| {
            if j == 0 {
                -d[1..].iter().map(|di| 1.0 / (di - x0)).sum::<f64>()
            } else {
                let num: f64 = d
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| i != 0 && i != j)
                    .map(|(_, di)| x0 - di)
                    .product();
                let den: f64 = d
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| i != j)
                    .map(|(_, di)| d[j] - di)
                    .product();
                num / den
            }
        })
        .collect()
}

/// Solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LighthillSettings {
    /// Water density, kg/m³.
    pub rho_kg_m3: f64,
    /// Rate of the uniform time grid the frames are resampled onto, Hz. Time
    /// derivatives are the spline's analytic ones, so this sets the output
    /// sampling (and the quadrature of means), not a difference step. The
    /// grid spacing is shrunk slightly so the grid ends on the last frame.
    pub resample_hz: f64,
    pub speed: SwimSpeed,
    pub tail_tangent: TailTangent,
    /// The splines through the frames in time (their second derivative is
    /// the acceleration in the reactive force): quintic by default, see
    /// [`crate::analysis::quintic`].
    pub time_spline: SplineKind,
}

impl Default for LighthillSettings {
    fn default() -> Self {
        Self {
            rho_kg_m3: WATER_DENSITY_KG_M3,
            resample_hz: 500.0,
            speed: SwimSpeed::BodyMean,
            tail_tangent: TailTangent::Auto,
            time_spline: SplineKind::Quintic,
        }
    }
}

/// Something about the result that limits what it means; the forces are
/// still valid.
#[derive(Debug, Clone, PartialEq)]
pub enum Caveat {
    /// Mean swimming speed is not positive: useful work is reported but the
    /// efficiency is undefined.
    NoForwardSpeed { mean_speed_m_s: f64 },
    /// Useful work plus wake energy is not (meaningfully) positive:
    /// efficiency undefined.
    NoEnergyInput,
    /// Mean thrust is not (meaningfully) positive: segment shares of thrust
    /// are undefined.
    NoNetThrust { mean_thrust_n: f64 },
}

/// Per-segment forces (eq. 4.13–4.17, see the docs for the reading).
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentForces {
    pub name: String,
    pub strips: Range<usize>,
    /// Sum of the strip normal forces that are positive (along `n`), N.
    pub positive_force_n: Vec<f64>,
    /// Centre of effort of the positive part as a parametric position `a`
    /// from the toes, m (eq. 4.17); `None` where there is no positive force.
    /// The lever arm about a joint at `a_j` is `|a − a_j|`.
    pub positive_centre_a_m: Vec<Option<f64>>,
    /// Sum of the negative strip normal forces (≤ 0), N.
    pub negative_force_n: Vec<f64>,
    pub negative_centre_a_m: Vec<Option<f64>>,
    /// The segment's part of the thrust `T(t)`: the forward component of its
    /// strips' reactive force, plus the trailing-edge term for the segment
    /// holding strip 0. Summed over segments covering the body: `T(t)`.
    pub thrust_n: Vec<f64>,
    pub mean_thrust_n: f64,
    /// `mean_thrust_n / mean T`; `None` when the mean thrust is not positive.
    pub thrust_share: Option<f64>,
}

/// Everything the solver computes, on the uniform grid `t_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct LighthillResult {
    pub t_s: Vec<f64>,
    /// +1 if the head points to +x, −1 if the record was mirrored.
    pub swim_direction: f64,
    /// Thrust `T(t)`, eq. 4.10, forward component, N.
    pub thrust_n: Vec<f64>,
    /// The trailing-edge part of `T(t)` (the `[..]_{a=0}` term of eq. 4.10);
    /// the rest is `−d/dt` of the forward momentum, which averages to zero
    /// over whole cycles.
    pub tail_thrust_n: Vec<f64>,
    /// Side force `Q(t)`, eq. 4.10, `z` component, N.
    pub side_force_n: Vec<f64>,
    /// Swimming speed used, m/s.
    pub speed_m_s: Vec<f64>,
    /// `T·U`, W.
    pub useful_power_w: Vec<f64>,
    /// Kinetic energy shed into the wake per unit time, `½ m w² u` at the
    /// toes (u = tangential speed of the toes through the water), W.
    pub wake_power_w: Vec<f64>,
    pub mean_thrust_n: f64,
    /// Largest `T` within `peak_window_s`, N.
    pub peak_thrust_n: f64,
    pub mean_side_force_n: f64,
    /// Largest `|Q|` within `peak_window_s`, N.
    pub peak_side_force_n: f64,
    /// Where the peaks are sought: the record less two mean frame intervals
    /// at each end (the whole record if that leaves nothing). Within about
    /// two frames of either end the spline's end condition, not the data,
    /// sets the accelerations, and so the forces there.
    pub peak_window_s: [f64; 2],
    pub mean_speed_m_s: f64,
    /// `W_O = ∫ T U dt`, eq. 4.22, J.
    pub work_out_j: f64,
    /// `∫ ½ m w² u dt` at the toes, J.
    pub wake_energy_j: f64,
    pub mean_useful_power_w: f64,
    pub mean_wake_power_w: f64,
    /// Wake energy over (useful work + wake energy).
    pub wake_fraction: Option<f64>,
    /// Froude efficiency `W_O / (W_O + wake energy)`.
    pub froude_efficiency: Option<f64>,
    /// Parametric position of each strip centre, m.
    pub strip_a_m: Vec<f64>,
    /// Added mass per length of each strip, kg/m.
    pub strip_mass_kg_m: Vec<f64>,
    /// Normal force of the water on each strip, `−m Δa dw/dt` along the
    /// strip's `n`, N, indexed `[strip][sample]`.
    pub strip_normal_force_n: Vec<Vec<f64>>,
    pub segments: Vec<SegmentForces>,
    /// The whole reactive force of the water on each strip, global `(x, z)`,
    /// N, indexed `[strip][sample]`: `−d/dt(m w n Δa)` plus the strip's part of
    /// the convective flux `∂/∂a(u m w n)`, i.e. `F_{i+1} − F_i` with
    /// `F_j = u m w n` at point `j` (`F = 0` at the head, as eq. 4.9 has no
    /// head term). Applied at `strip_centre_m`. With `trailing_edge_force_n`
    /// these sum to `(T, Q)` at every sample (see the docs).
    pub strip_force_n: Vec<Vec<[f64; 2]>>,
    /// Global position of each strip's centre, m, `[strip][sample]`.
    pub strip_centre_m: Vec<Vec<[f64; 2]>>,
    /// The pressure term of the wake plane at the trailing edge,
    /// `½ m w² τ` at `a = 0`, global `(x, z)`, N; applied at `toe_point_m`.
    pub trailing_edge_force_n: Vec<[f64; 2]>,
    /// Global position of the trailing edge (`a = 0`), m.
    pub toe_point_m: Vec<[f64; 2]>,
    /// Resistive drag balancing the mean thrust (thesis eq. 5.1); `None` when
    /// there is no net thrust or no forward speed to balance it with.
    pub drag: Option<EquivalentDrag>,
    pub caveats: Vec<Caveat>,
}

/// The thesis's equivalent drag (eq. 5.1, `T̄ = ½ ρ V̄² S C_D`), taken as a
/// quadratic drag `D(t) = ½ ρ C_D S U(t)|U(t)|` against the swimming
/// direction whose mean over the record equals the mean thrust, and spread
/// over the strips in proportion to their planform area `s Δa`.
#[derive(Debug, Clone, PartialEq)]
pub struct EquivalentDrag {
    /// `C_D S`, m²: `2 T̄ / (ρ <U|U|>)`. Divide by a frontal area (the thesis:
    /// kick amplitude × breadth at the pelvis) for `C_D`.
    pub drag_area_m2: f64,
    /// Drag magnitude per sample, N, positive against the swimming direction.
    pub drag_n: Vec<f64>,
    /// Mean drag, N (equals the mean thrust).
    pub mean_drag_n: f64,
    /// Share of the drag on each strip (sums to 1).
    pub strip_share: Vec<f64>,
    /// Global unit vector the drag acts along (`(−direction, 0)`).
    pub direction: [f64; 2],
}

/// Why the solver could not run.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LighthillError {
    #[error("the body needs at least 3 points along its length, got {0}")]
    TooFewPoints(usize),
    #[error("at least 4 frames are needed, got {0}")]
    TooFewFrames(usize),
    #[error("{what}: expected {expected} values, got {found}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("frame {frame} has {found} points, expected {expected}")]
    FramePoints {
        frame: usize,
        expected: usize,
        found: usize,
    },
    #[error("{what}[{index}] is not a finite number")]
    NonFinite { what: &'static str, index: usize },
    #[error("point {point} of frame {frame} is not a finite number")]
    NonFinitePoint { frame: usize, point: usize },
    #[error("{what} must increase strictly ({what}[{index}] does not)")]
    NotIncreasing { what: &'static str, index: usize },
    #[error("depth at point {point} is negative or not finite")]
    InvalidDepth { point: usize },
    #[error("setting {name}: {reason}")]
    InvalidSetting { name: &'static str, reason: String },
    #[error("segment {name:?}: {reason}")]
    InvalidSegment { name: String, reason: String },
    #[error("strip {strip} has (almost) zero length at t = {t_s:.4} s")]
    DegenerateStrip { strip: usize, t_s: f64 },
    #[error("cannot tell which way the body points: toes and head have the same mean x")]
    NoSwimDirection,
    #[error(
        "the measured speed covers {start_s:.3}..{end_s:.3} s but the motion spans {need_start_s:.3}..{need_end_s:.3} s"
    )]
    SpeedSeriesTooShort {
        start_s: f64,
        end_s: f64,
        need_start_s: f64,
        need_end_s: f64,
    },
    #[error("spline: {0}")]
    Spline(#[from] SplineError),
    #[error("the computation produced a non-finite {0}")]
    NonFiniteResult(&'static str),
}

fn check_increasing(what: &'static str, v: &[f64]) -> Result<(), LighthillError> {
    if let Some(index) = v.iter().position(|x| !x.is_finite()) {
        return Err(LighthillError::NonFinite { what, index });
    }
    if let Some(i) = v.windows(2).position(|w| w[1] <= w[0]) {
        return Err(LighthillError::NotIncreasing { what, index: i + 1 });
    }
    Ok(())
}

impl BodyMotion {
    pub fn frames(&self) -> usize {
        self.t_s.len()
    }

    pub fn points(&self) -> usize {
        self.a_m.len()
    }

    /// Checks shapes, finiteness and ordering.
    pub fn validate(&self) -> Result<(), LighthillError> {
        let (nf, np) = (self.frames(), self.points());
        if np < 3 {
            return Err(LighthillError::TooFewPoints(np));
        }
        if nf < 4 {
            return Err(LighthillError::TooFewFrames(nf));
        }
        for (what, rows) in [("x_m frames", &self.x_m), ("z_m frames", &self.z_m)] {
            if rows.len() != nf {
                return Err(LighthillError::LengthMismatch {
                    what,
                    expected: nf,
                    found: rows.len(),
                });
            }
        }
        check_increasing("t_s", &self.t_s)?;
        check_increasing("a_m", &self.a_m)?;
        for (frame, (xr, zr)) in self.x_m.iter().zip(&self.z_m).enumerate() {
            for row in [xr, zr] {
                if row.len() != np {
                    return Err(LighthillError::FramePoints {
                        frame,
                        expected: np,
                        found: row.len(),
                    });
                }
            }
            if let Some(point) = xr
                .iter()
                .zip(zr)
                .position(|(x, z)| !x.is_finite() || !z.is_finite())
            {
                return Err(LighthillError::NonFinitePoint { frame, point });
            }
        }
        Ok(())
    }

    /// +1 if the head points to +x on average, −1 if to −x.
    pub fn swim_direction(&self) -> Result<f64, LighthillError> {
        self.validate()?;
        let last = self.points() - 1;
        let mean: f64 = self.x_m.iter().map(|r| r[last] - r[0]).sum::<f64>() / self.frames() as f64;
        let scale = self.a_m[last] - self.a_m[0];
        if mean.abs() > 1e-9 * scale {
            Ok(mean.signum())
        } else {
            Err(LighthillError::NoSwimDirection)
        }
    }

    /// Re-samples the points (and the depth profile) onto new parametric
    /// positions by linear interpolation along `a` in each frame, as the
    /// thesis does to give each segment its number of strips (§4.4). For a
    /// body of straight segments, keep the joints among `a_new_m` so the
    /// strips stay straight.
    pub fn restrip(
        &self,
        depth_m: &[f64],
        a_new_m: &[f64],
    ) -> Result<(BodyMotion, Vec<f64>), LighthillError> {
        self.validate()?;
        check_depth(depth_m, self.points())?;
        if a_new_m.len() < 3 {
            return Err(LighthillError::TooFewPoints(a_new_m.len()));
        }
        check_increasing("a_new_m", a_new_m)?;
        let (a0, a1) = (self.a_m[0], self.a_m[self.points() - 1]);
        if a_new_m[0] < a0 - 1e-12 || a_new_m[a_new_m.len() - 1] > a1 + 1e-12 {
            return Err(LighthillError::InvalidSetting {
                name: "a_new_m",
                reason: format!("must lie within the body, {a0}..{a1} m"),
            });
        }
        let lerp = |row: &[f64]| -> Vec<f64> {
            a_new_m
                .iter()
                .map(|&a| {
                    let j = self
                        .a_m
                        .partition_point(|&k| k <= a)
                        .saturating_sub(1)
                        .min(self.points() - 2);
                    let f = (a - self.a_m[j]) / (self.a_m[j + 1] - self.a_m[j]);
                    row[j] + f * (row[j + 1] - row[j])
                })
                .collect()
        };
        let motion = BodyMotion {
            t_s: self.t_s.clone(),
            a_m: a_new_m.to_vec(),
            x_m: self.x_m.iter().map(|r| lerp(r)).collect(),
            z_m: self.z_m.iter().map(|r| lerp(r)).collect(),
        };
        Ok((motion, lerp(depth_m)))
    }

    /// Thesis §4.4: the digitised swimmer is given in a frame fixed at the
    /// hands (the last point); subtract the finger-tip `x` in each frame and
    /// add the global displacement `∫ U dt` from the first frame, along the
    /// way the head points. `speed` must be `Constant` or `Measured`.
    pub fn placed_in_pool(&self, speed: &SwimSpeed) -> Result<BodyMotion, LighthillError> {
        self.placed_in_pool_at(speed, self.points() - 1)
    }

    /// As [`placed_in_pool`](Self::placed_in_pool), but the point that moves
    /// with `∫ U dt` is `reference` (an index along the body): the point the
    /// speed was measured at. A tow line belted at the waist measures the
    /// hip; the hands move relative to it as the body flexes (in a `t1`
    /// kick by ±2 cm at 2.3 Hz, about ±4 m/s² — a horizontal acceleration
    /// of the whole body that the hand-fixed frame invents, and which the
    /// inverse dynamics must then balance by a residual force at the root).
    pub fn placed_in_pool_at(
        &self,
        speed: &SwimSpeed,
        reference: usize,
    ) -> Result<BodyMotion, LighthillError> {
        if reference >= self.points() {
            return Err(LighthillError::InvalidSetting {
                name: "reference",
                reason: format!(
                    "point {reference} is not on the body ({} points)",
                    self.points()
                ),
            });
        }
        let dir = self.swim_direction()?;
        let (t0, t1) = (self.t_s[0], self.t_s[self.frames() - 1]);
        let displacement: Vec<f64> = match speed {
            SwimSpeed::BodyMean => {
                return Err(LighthillError::InvalidSetting {
                    name: "speed",
                    reason: "placing a hand-fixed body needs a given or measured speed".into(),
                });
            }
            SwimSpeed::Constant { speed_m_s } => {
                check_constant_speed(*speed_m_s)?;
                self.t_s.iter().map(|t| speed_m_s * (t - t0)).collect()
            }
            SwimSpeed::Measured { t_s, speed_m_s } => {
                let spline = measured_speed_spline(t_s, speed_m_s, t0, t1)?;
                let base = spline.integral_to(t0);
                self.t_s
                    .iter()
                    .map(|&t| spline.integral_to(t) - base)
                    .collect()
            }
        };
        let x_m = self
            .x_m
            .iter()
            .zip(&displacement)
            .map(|(row, d)| row.iter().map(|x| x - row[reference] + dir * d).collect())
            .collect();
        Ok(BodyMotion {
            t_s: self.t_s.clone(),
            a_m: self.a_m.clone(),
            x_m,
            z_m: self.z_m.clone(),
        })
    }
}

fn check_depth(depth_m: &[f64], np: usize) -> Result<(), LighthillError> {
    if depth_m.len() != np {
        return Err(LighthillError::LengthMismatch {
            what: "depth_m",
            expected: np,
            found: depth_m.len(),
        });
    }
    if let Some(point) = depth_m.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
        return Err(LighthillError::InvalidDepth { point });
    }
    Ok(())
}

fn check_constant_speed(speed_m_s: f64) -> Result<(), LighthillError> {
    if speed_m_s.is_finite() {
        Ok(())
    } else {
        Err(LighthillError::InvalidSetting {
            name: "speed",
            reason: "constant speed must be finite".into(),
        })
    }
}

fn measured_speed_spline(
    t_s: &[f64],
    speed_m_s: &[f64],
    need_start_s: f64,
    need_end_s: f64,
) -> Result<CubicSpline, LighthillError> {
    if t_s.len() != speed_m_s.len() {
        return Err(LighthillError::LengthMismatch {
            what: "measured speed_m_s",
            expected: t_s.len(),
            found: speed_m_s.len(),
        });
    }
    if t_s.len() < 2 {
        return Err(LighthillError::InvalidSetting {
            name: "speed",
            reason: "a measured speed needs at least 2 samples".into(),
        });
    }
    check_increasing("measured t_s", t_s)?;
    if let Some(index) = speed_m_s.iter().position(|v| !v.is_finite()) {
        return Err(LighthillError::NonFinite {
            what: "measured speed_m_s",
            index,
        });
    }
    // Allow a microsecond of clock rounding at either end.
    let (start_s, end_s) = (t_s[0], t_s[t_s.len() - 1]);
    if start_s > need_start_s + 1e-6 || end_s < need_end_s - 1e-6 {
        return Err(LighthillError::SpeedSeriesTooShort {
            start_s,
            end_s,
            need_start_s,
            need_end_s,
        });
    }
    Ok(CubicSpline::natural(t_s, speed_m_s)?)
}

/// Mean of a uniformly sampled series over the grid's span (trapezoid).
fn mean_uniform(y: &[f64]) -> f64 {
    let n = y.len();
    if n < 2 {
        return y.first().copied().unwrap_or(0.0);
    }
    (y.iter().sum::<f64>() - (y[0] + y[n - 1]) / 2.0) / (n - 1) as f64
}

/// Largest number of grid samples times strips the solver will allocate.
const MAX_STRIP_SAMPLES: usize = 50_000_000;

/// Solves eq. 4.10 for the body's motion.
///
/// `depth_m` is the depth profile `s(a)` at the body points, m (the lateral
/// breadth for dolphin kick, §4.3.1); strip masses use the depth at the strip
/// centre (linear interpolation, as the thesis's magenta line) and the
/// trailing-edge term the depth at the toes, `depth_m[0]`.
pub fn solve(
    motion: &BodyMotion,
    depth_m: &[f64],
    segments: &[Segment],
    settings: &LighthillSettings,
) -> Result<LighthillResult, LighthillError> {
    motion.validate()?;
    let np = motion.points();
    let ns = np - 1;
    check_depth(depth_m, np)?;
    let rho = settings.rho_kg_m3;
    if !(rho.is_finite() && rho > 0.0) {
        return Err(LighthillError::InvalidSetting {
            name: "rho_kg_m3",
            reason: format!("must be positive and finite, got {rho}"),
        });
    }
    let rate = settings.resample_hz;
    let (t0, t1) = (motion.t_s[0], motion.t_s[motion.frames() - 1]);
    if !(rate.is_finite() && rate > 0.0) || (t1 - t0) * rate * ns as f64 > MAX_STRIP_SAMPLES as f64
    {
        return Err(LighthillError::InvalidSetting {
            name: "resample_hz",
            reason: format!(
                "must be positive and give at most {MAX_STRIP_SAMPLES} strip samples, got {rate}"
            ),
        });
    }
    let mut strip_segment: Vec<Option<usize>> = vec![None; ns];
    for (si, seg) in segments.iter().enumerate() {
        if seg.first_point >= seg.last_point || seg.last_point >= np {
            return Err(LighthillError::InvalidSegment {
                name: seg.name.clone(),
                reason: format!(
                    "points {}..={} do not span a strip of a body of {np} points",
                    seg.first_point, seg.last_point
                ),
            });
        }
        for slot in &mut strip_segment[seg.strips()] {
            if let Some(other) = slot.replace(si) {
                return Err(LighthillError::InvalidSegment {
                    name: seg.name.clone(),
                    reason: format!("shares strips with segment {:?}", segments[other].name),
                });
            }
        }
    }
    let dir = motion.swim_direction()?;

    let grid = uniform_grid(t0, t1, rate)?;
    let n_t = grid.len();
    let duration_s = t1 - t0;

    // The speed and its rate of change (for the exact useful work).
    let (speed, speed_dot): (Vec<f64>, Vec<f64>) = match &settings.speed {
        SwimSpeed::BodyMean => {
            let (first, last) = (&motion.x_m[0], &motion.x_m[motion.frames() - 1]);
            let mean_disp =
                dir * last.iter().zip(first).map(|(b, a)| b - a).sum::<f64>() / np as f64;
            (vec![mean_disp / duration_s; n_t], vec![0.0; n_t])
        }
        SwimSpeed::Constant { speed_m_s } => {
            check_constant_speed(*speed_m_s)?;
            (vec![*speed_m_s; n_t], vec![0.0; n_t])
        }
        SwimSpeed::Measured { t_s, speed_m_s } => measured_speed_spline(t_s, speed_m_s, t0, t1)?
            .evaluate_sorted(&grid)
            .into_iter()
            .map(|p| (p.value, p.first))
            .unzip(),
    };

    // Kinematics of every point on the grid: the spline through the frames
    // gives value, velocity and acceleration analytically.
    let track =
        |rows: &[Vec<f64>], j: usize, sign: f64| -> Result<Vec<SplinePoint>, LighthillError> {
            let y: Vec<f64> = rows.iter().map(|r| sign * r[j]).collect();
            Ok(Interpolant::new(&motion.t_s, &y, settings.time_spline)?.evaluate_sorted(&grid))
        };
    let mut xk = Vec::with_capacity(np);
    let mut zk = Vec::with_capacity(np);
    for j in 0..np {
        xk.push(track(&motion.x_m, j, dir)?);
        zk.push(track(&motion.z_m, j, 1.0)?);
    }

    let da: Vec<f64> = motion.a_m.windows(2).map(|w| w[1] - w[0]).collect();
    let strip_a_m: Vec<f64> = motion.a_m.windows(2).map(|w| (w[0] + w[1]) / 2.0).collect();
    let strip_mass_kg_m: Vec<f64> = depth_m
        .windows(2)
        .map(|s| added_mass_kg_m((s[0] + s[1]) / 2.0, rho))
        .collect();
    let tail_mass_kg_m = added_mass_kg_m(depth_m[0], rho);
    let four_point = np >= 4
        && match settings.tail_tangent {
            TailTangent::FirstStrip => false,
            TailTangent::FourPoint => true,
            TailTangent::Auto => strip_segment[0]
                .is_none_or(|s| strip_segment[..3.min(ns)].iter().all(|x| *x == Some(s))),
        };
    let tail_weights = endpoint_derivative_weights(&motion.a_m[..4.min(np)]);

    let n_seg = segments.len();
    let mut strip_normal = vec![vec![0.0; n_t]; ns];
    let mut strip_force = vec![vec![[0.0; 2]; n_t]; ns];
    let mut strip_centre = vec![vec![[0.0; 2]; n_t]; ns];
    let mut trailing_edge = vec![[0.0; 2]; n_t];
    let mut toe_point = vec![[0.0; 2]; n_t];
    let mut thrust = vec![0.0; n_t];
    let mut tail_thrust = vec![0.0; n_t];
    let mut tail_side = vec![0.0; n_t];
    let mut side = vec![0.0; n_t];
    let mut wake_power = vec![0.0; n_t];
    let mut seg_thrust = vec![vec![0.0; n_t]; n_seg];
    let mut seg_pos = vec![vec![0.0; n_t]; n_seg];
    let mut seg_neg = vec![vec![0.0; n_t]; n_seg];
    let mut seg_pos_centre = vec![vec![None; n_t]; n_seg];
    let mut seg_neg_centre = vec![vec![None; n_t]; n_seg];
    let mut pos_moment = vec![0.0; n_seg];
    let mut neg_moment = vec![0.0; n_seg];
    // Momentum of the water beside the body, Σ m w n Δa (forward and z
    // components), in total and per segment, at the first and last sample:
    // the mean of its time derivative over the record is exactly
    // ΔG / duration (issue 11, point 6), with no quadrature of the
    // spline's piecewise-linear accelerations.
    let mut momentum = [[0.0; 2]; 2];
    let mut forward_momentum = vec![0.0; n_t];
    let mut seg_momentum = vec![[0.0; 2]; n_seg];
    let mut seg_momentum_first = vec![0.0; n_seg];
    let mut tangents = vec![(1.0, 0.0); ns];
    // Convective momentum flux u m w n at each point (internal frame).
    let mut flux = vec![[0.0; 2]; np];
    let point_mass_kg_m: Vec<f64> = depth_m.iter().map(|s| added_mass_kg_m(*s, rho)).collect();

    for k in 0..n_t {
        let mut fx_total = 0.0;
        let mut fz_total = 0.0;
        let mut g = [0.0; 2];
        pos_moment.fill(0.0);
        neg_moment.fill(0.0);
        seg_momentum.iter_mut().for_each(|m| *m = [0.0; 2]);
        for i in 0..ns {
            let (dx, dz) = (
                xk[i + 1][k].value - xk[i][k].value,
                zk[i + 1][k].value - zk[i][k].value,
            );
            let len = dx.hypot(dz);
            if len <= 1e-9 * da[i] {
                return Err(LighthillError::DegenerateStrip {
                    strip: i,
                    t_s: grid[k],
                });
            }
            tangents[i] = (dx / len, dz / len);
        }
        // Trailing-edge term of eq. 4.10 at a = 0: the toes' velocity with
        // the body's tangent there (see `TailTangent`).
        let (vx0, vz0) = (xk[0][k].first, zk[0][k].first);
        let (tx0, tz0) = if four_point {
            let (mut tx, mut tz) = (0.0, 0.0);
            for (j, c) in tail_weights.iter().enumerate() {
                tx += c * xk[j][k].value;
                tz += c * zk[j][k].value;
            }
            let len = tx.hypot(tz);
            if len <= 1e-9 {
                return Err(LighthillError::DegenerateStrip {
                    strip: 0,
                    t_s: grid[k],
                });
            }
            (tx / len, tz / len)
        } else {
            tangents[0]
        };
        let w0 = vx0 * -tz0 + vz0 * tx0;
        let u0 = vx0 * tx0 + vz0 * tz0;
        let m0 = tail_mass_kg_m;
        flux[0] = [u0 * m0 * w0 * -tz0, u0 * m0 * w0 * tx0];
        // Interior points: the tangent bisects the neighbouring strips'.
        for j in 1..np - 1 {
            let (ta, tb) = (tangents[j - 1], tangents[j]);
            let (bx, bz) = (ta.0 + tb.0, ta.1 + tb.1);
            let bl = bx.hypot(bz).max(1e-12);
            let (tx, tz) = (bx / bl, bz / bl);
            let (vx, vz) = (xk[j][k].first, zk[j][k].first);
            let (w, u) = (-vx * tz + vz * tx, vx * tx + vz * tz);
            let mwu = point_mass_kg_m[j] * w * u;
            flux[j] = [mwu * -tz, mwu * tx];
        }
        // No flux at the head: eq. 4.9 has no head term, so the strips'
        // convective parts telescope to −F_0, the trailing edge's.
        flux[np - 1] = [0.0; 2];
        for i in 0..ns {
            let (x0, x1) = (xk[i][k], xk[i + 1][k]);
            let (z0, z1) = (zk[i][k], zk[i + 1][k]);
            let len = (x1.value - x0.value).hypot(z1.value - z0.value);
            let (tx, tz) = tangents[i];
            // Rate of turning of the tangent: the part of the relative
            // end-point velocity normal to the strip, over its length.
            let (ddx, ddz) = (x1.first - x0.first, z1.first - z0.first);
            let along = tx * ddx + tz * ddz;
            let (tdx, tdz) = ((ddx - tx * along) / len, (ddz - tz * along) / len);
            let (nx, nz) = (-tz, tx);
            let (ndx, ndz) = (-tdz, tdx);
            // The strip centre moves with the mean of its end points.
            let (vx, vz) = ((x0.first + x1.first) / 2.0, (z0.first + z1.first) / 2.0);
            let (ax, az) = ((x0.second + x1.second) / 2.0, (z0.second + z1.second) / 2.0);
            // Eq. 4.7: w = z_t x_a − x_t z_a, the normal velocity.
            let w = vx * nx + vz * nz;
            let w_dot = ax * nx + az * nz + vx * ndx + vz * ndz;
            let m_da = strip_mass_kg_m[i] * da[i];
            // −d/dt of the strip's momentum m w n Δa (eq. 4.6): its normal
            // part is the strip normal force; both parts enter T and Q.
            let f_normal = -m_da * w_dot;
            let fx = -m_da * (w_dot * nx + w * ndx);
            let fz = -m_da * (w_dot * nz + w * ndz);
            strip_normal[i][k] = f_normal;
            fx_total += fx;
            fz_total += fz;
            g[0] += m_da * w * nx;
            g[1] += m_da * w * nz;
            // Lighthill 1971's force per unit length,
            // −(∂/∂t − ∂/∂a (u ·)) (m w n), integrated over the strip.
            let cx = fx + flux[i + 1][0] - flux[i][0];
            let cz = fz + flux[i + 1][1] - flux[i][1];
            strip_force[i][k] = [dir * cx, cz];
            strip_centre[i][k] = [
                dir * (x0.value + x1.value) / 2.0,
                (z0.value + z1.value) / 2.0,
            ];
            if let Some(s) = strip_segment[i] {
                seg_thrust[s][k] += fx;
                seg_momentum[s][0] += m_da * w * nx;
                if f_normal > 0.0 {
                    seg_pos[s][k] += f_normal;
                    pos_moment[s] += strip_a_m[i] * f_normal;
                } else {
                    seg_neg[s][k] += f_normal;
                    neg_moment[s] += strip_a_m[i] * f_normal;
                }
            }
        }
        let tail_x = m0 * w0 * vz0 - 0.5 * m0 * w0 * w0 * tx0;
        let tail_z = -m0 * w0 * vx0 - 0.5 * m0 * w0 * w0 * tz0;
        let half_mw2 = 0.5 * m0 * w0 * w0;
        trailing_edge[k] = [dir * half_mw2 * tx0, half_mw2 * tz0];
        toe_point[k] = [dir * xk[0][k].value, zk[0][k].value];
        tail_thrust[k] = tail_x;
        tail_side[k] = tail_z;
        thrust[k] = tail_x + fx_total;
        side[k] = tail_z + fz_total;
        wake_power[k] = 0.5 * m0 * w0 * w0 * u0;
        if let Some(s) = strip_segment[0] {
            seg_thrust[s][k] += tail_x;
        }
        for s in 0..n_seg {
            if seg_pos[s][k] > 0.0 {
                seg_pos_centre[s][k] = Some(pos_moment[s] / seg_pos[s][k]);
            }
            if seg_neg[s][k] < 0.0 {
                seg_neg_centre[s][k] = Some(neg_moment[s] / seg_neg[s][k]);
            }
        }
        forward_momentum[k] = g[0];
        if k == 0 {
            momentum[0] = g;
            for s in 0..n_seg {
                seg_momentum_first[s] = seg_momentum[s][0];
            }
        }
        if k == n_t - 1 {
            momentum[1] = g;
        }
    }

    let useful_power: Vec<f64> = thrust.iter().zip(&speed).map(|(t, u)| t * u).collect();

    // Means and work in the exact form: the momentum term −dG/dt averages
    // to −ΔG / duration, and ∫ −(dG/dt) U dt = −[G U] + ∫ G U̇ dt (parts), so
    // only the smooth trailing-edge terms (velocities, not accelerations)
    // and G U̇ are left to the trapezoid.
    let (g_first, g_last) = (momentum[0], momentum[1]);
    let mean_thrust_n = mean_uniform(&tail_thrust) - (g_last[0] - g_first[0]) / duration_s;
    let mean_side_force_n = mean_uniform(&tail_side) - (g_last[1] - g_first[1]) / duration_s;
    let mean_speed_m_s = mean_uniform(&speed);
    let tail_power: Vec<f64> = tail_thrust.iter().zip(&speed).map(|(t, u)| t * u).collect();
    let g_u_dot: Vec<f64> = forward_momentum
        .iter()
        .zip(&speed_dot)
        .map(|(g, ud)| g * ud)
        .collect();
    let g_u_dot_mean = mean_uniform(&g_u_dot);
    let mean_useful_power_w = mean_uniform(&tail_power)
        - (g_last[0] * speed[n_t - 1] - g_first[0] * speed[0]) / duration_s
        + g_u_dot_mean;
    let mean_wake_power_w = mean_uniform(&wake_power);
    for (what, v) in [
        ("thrust", mean_thrust_n),
        ("side force", mean_side_force_n),
        ("speed", mean_speed_m_s),
        ("useful power", mean_useful_power_w),
        ("wake power", mean_wake_power_w),
    ] {
        if !v.is_finite() {
            return Err(LighthillError::NonFiniteResult(what));
        }
    }
    let work_out_j = mean_useful_power_w * duration_s;
    let wake_energy_j = mean_wake_power_w * duration_s;

    // Rounding noise of a body that does (almost) nothing must not turn into
    // an efficiency or shares: compare with the added-mass scales.
    let added_mass_kg: f64 = strip_mass_kg_m.iter().zip(&da).map(|(m, d)| m * d).sum();
    let v_max_m_s = xk
        .iter()
        .zip(&zk)
        .flat_map(|(xs, zs)| xs.iter().zip(zs).map(|(x, z)| x.first.hypot(z.first)))
        .fold(0.0, f64::max);
    let body_m = motion.a_m[np - 1] - motion.a_m[0];
    let force_floor_n = 1e-9 * added_mass_kg * v_max_m_s * v_max_m_s / body_m;
    let energy_floor_j = force_floor_n * (body_m + v_max_m_s * duration_s);

    let mut caveats = Vec::new();
    let total_j = work_out_j + wake_energy_j;
    let (froude_efficiency, wake_fraction) = if mean_speed_m_s <= 0.0 {
        caveats.push(Caveat::NoForwardSpeed { mean_speed_m_s });
        (None, None)
    } else if total_j <= energy_floor_j {
        caveats.push(Caveat::NoEnergyInput);
        (None, None)
    } else {
        (Some(work_out_j / total_j), Some(wake_energy_j / total_j))
    };
    let has_thrust = mean_thrust_n > force_floor_n;
    if !has_thrust && !segments.is_empty() {
        caveats.push(Caveat::NoNetThrust { mean_thrust_n });
    }

    let segments_out = segments
        .iter()
        .zip(seg_thrust)
        .zip(seg_pos.into_iter().zip(seg_neg))
        .zip(seg_pos_centre.into_iter().zip(seg_neg_centre))
        .enumerate()
        .map(|(si, (((seg, thrust_n), (pos, neg)), (pos_c, neg_c)))| {
            // The segment's momentum part in the exact form; the tail
            // segment adds the trailing-edge term's mean.
            let mut mean = -(seg_momentum[si][0] - seg_momentum_first[si]) / duration_s;
            if strip_segment[0] == Some(si) {
                mean += mean_uniform(&tail_thrust);
            }
            SegmentForces {
                name: seg.name.clone(),
                strips: seg.strips(),
                positive_force_n: pos,
                positive_centre_a_m: pos_c,
                negative_force_n: neg,
                negative_centre_a_m: neg_c,
                thrust_n,
                mean_thrust_n: mean,
                thrust_share: has_thrust.then(|| mean / mean_thrust_n),
            }
        })
        .collect();

    // Equivalent drag (thesis eq. 5.1): quadratic in the swimming speed,
    // scaled so its mean over the record is the mean thrust, spread over the
    // strips by planform area (skin friction scales with wetted area, whose
    // perimeter scales with the breadth for similar sections).
    let u_abs_u: Vec<f64> = speed.iter().map(|u| u * u.abs()).collect();
    let mean_u_abs_u = mean_uniform(&u_abs_u);
    let drag = (has_thrust && mean_speed_m_s > 0.0 && mean_u_abs_u > 0.0).then(|| {
        let k = mean_thrust_n / mean_u_abs_u;
        let areas: Vec<f64> = depth_m
            .windows(2)
            .zip(&da)
            .map(|(s, d)| (s[0] + s[1]) / 2.0 * d)
            .collect();
        let total: f64 = areas.iter().sum();
        let strip_share = if total > 0.0 {
            areas.iter().map(|a| a / total).collect()
        } else {
            vec![1.0 / ns as f64; ns]
        };
        EquivalentDrag {
            drag_area_m2: 2.0 * k / rho,
            drag_n: u_abs_u.iter().map(|v| k * v).collect(),
            mean_drag_n: k * mean_u_abs_u,
            strip_share,
            direction: [-dir, 0.0],
        }
    });

    let edge_s = 2.0 * duration_s / (motion.frames() - 1) as f64;
    let peak_window_s = if duration_s > 3.0 * edge_s {
        [t0 + edge_s, t1 - edge_s]
    } else {
        [t0, t1]
    };
    let in_window = |t: &f64| *t >= peak_window_s[0] && *t <= peak_window_s[1];
    let peak_thrust_n = grid
        .iter()
        .zip(&thrust)
        .filter(|(t, _)| in_window(t))
        .fold(f64::NEG_INFINITY, |m, (_, v)| m.max(*v));
    let peak_side_force_n = grid
        .iter()
        .zip(&side)
        .filter(|(t, _)| in_window(t))
        .fold(0.0_f64, |m, (_, v)| m.max(v.abs()));

    Ok(LighthillResult {
        t_s: grid,
        swim_direction: dir,
        peak_thrust_n,
        peak_side_force_n,
        peak_window_s,
        mean_side_force_n,
        thrust_n: thrust,
        tail_thrust_n: tail_thrust,
        side_force_n: side,
        speed_m_s: speed,
        useful_power_w: useful_power,
        wake_power_w: wake_power,
        mean_thrust_n,
        mean_speed_m_s,
        work_out_j,
        wake_energy_j,
        mean_useful_power_w,
        mean_wake_power_w,
        wake_fraction,
        froude_efficiency,
        strip_a_m,
        strip_mass_kg_m,
        strip_normal_force_n: strip_normal,
        segments: segments_out,
        strip_force_n: strip_force,
        strip_centre_m: strip_centre,
        trailing_edge_force_n: trailing_edge,
        toe_point_m: toe_point,
        drag,
        caveats,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const RHO: f64 = WATER_DENSITY_KG_M3;

    fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
            .collect()
    }

    /// Frames of a body described by `f(a, t) -> (x, z)`.
    fn sampled(a_m: &[f64], t_s: &[f64], f: impl Fn(f64, f64) -> (f64, f64)) -> BodyMotion {
        let mut x_m = Vec::new();
        let mut z_m = Vec::new();
        for &t in t_s {
            let (xr, zr): (Vec<f64>, Vec<f64>) = a_m.iter().map(|&a| f(a, t)).unzip();
            x_m.push(xr);
            z_m.push(zr);
        }
        BodyMotion {
            t_s: t_s.to_vec(),
            a_m: a_m.to_vec(),
            x_m,
            z_m,
        }
    }

    /// A straight body swimming at `u` in +x with a small wave
    /// `z = amp cos(k a + ω t)` travelling tailward at `v = ω/k` relative to
    /// it: in the body frame (x' = −a, water streaming at +U) this is
    /// Lighthill's h = amp cos(k x' − ω t).
    struct Wave {
        len_m: f64,
        points: usize,
        amp_m: f64,
        u_m_s: f64,
        v_m_s: f64,
        freq_hz: f64,
        fps: f64,
        periods: usize,
    }

    impl Wave {
        fn small(v_over_u: f64) -> Self {
            Wave {
                len_m: 1.0,
                points: 41,
                amp_m: 0.005,
                u_m_s: 1.0,
                v_m_s: v_over_u,
                freq_hz: 2.0,
                fps: 50.0,
                periods: 10,
            }
        }

        fn motion(&self) -> BodyMotion {
            let omega = 2.0 * PI * self.freq_hz;
            let k = omega / self.v_m_s;
            let frames = (self.periods as f64 / self.freq_hz * self.fps).round() as usize + 1;
            let t = linspace(0.0, self.periods as f64 / self.freq_hz, frames);
            let a = linspace(0.0, self.len_m, self.points);
            sampled(&a, &t, |a, t| {
                (a + self.u_m_s * t, self.amp_m * (k * a + omega * t).cos())
            })
        }
    }

    fn depth(n: usize, s: f64) -> Vec<f64> {
        vec![s; n]
    }

    #[test]
    fn small_amplitude_limit_matches_lighthill_1960() {
        let s = 0.1;
        let m = added_mass_kg_m(s, RHO);
        for v_over_u in [1.25, 1.5, 2.0, 3.0] {
            let wave = Wave::small(v_over_u);
            let omega = 2.0 * PI * wave.freq_hz;
            let r = solve(
                &wave.motion(),
                &depth(wave.points, s),
                &[],
                &LighthillSettings::default(),
            )
            .unwrap();
            let u = wave.u_m_s;
            let v = wave.v_m_s;
            let thrust = m * wave.amp_m.powi(2) * omega * omega * (1.0 - u * u / (v * v)) / 4.0;
            let eta = (1.0 + u / v) / 2.0;
            let thrust_ratio = r.mean_thrust_n / thrust;
            let eta_ratio = r.froude_efficiency.unwrap() / eta;
            println!(
                "V/U = {v_over_u}: T = {:.6} N (analytic {thrust:.6}), ratio {thrust_ratio:.5}; \
                 eta = {:.5} (analytic {eta:.5}), ratio {eta_ratio:.5}",
                r.mean_thrust_n,
                r.froude_efficiency.unwrap()
            );
            assert!(
                (thrust_ratio - 1.0).abs() < 0.02,
                "V/U {v_over_u}: {thrust_ratio}"
            );
            assert!(
                (eta_ratio - 1.0).abs() < 0.02,
                "V/U {v_over_u}: {eta_ratio}"
            );
            assert!((r.mean_speed_m_s - u).abs() < 1e-12);
            assert!(r.caveats.is_empty());
        }
    }

    /// A human-like dolphin kick: six straight segments (foot, shank, thigh,
    /// trunk, arm, hand; joints at a = 0, 0.25, 0.70, 1.15, 1.70, 2.30,
    /// 2.50 m) whose angles swing as a wave travelling tailward, chained
    /// from the finger tips, which move forward at `u` with a small heave.
    /// Inextensible by construction. Returns the motion, the depth profile
    /// (lateral breadth, feet together, arms overhead) and the segments.
    struct Kick {
        freq_hz: f64,
        u_m_s: f64,
        kicks: usize,
        fps: f64,
        strips: [usize; 6],
        /// Factor on every segment's swing amplitude.
        swing: f64,
    }

    const JOINT_A_M: [f64; 7] = [0.0, 0.25, 0.70, 1.15, 1.70, 2.30, 2.50];
    const JOINT_DEPTH_M: [f64; 7] = [0.16, 0.14, 0.22, 0.36, 0.44, 0.12, 0.06];
    const SEGMENT_NAMES: [&str; 6] = ["foot", "shank", "thigh", "trunk", "arm", "hand"];
    /// Swing amplitude (rad) and phase lag (rad) of each segment's angle.
    const SWING_RAD: [f64; 6] = [0.55, 0.35, 0.25, 0.10, 0.05, 0.05];
    const LAG_RAD: [f64; 6] = [2.9, 2.3, 1.5, 0.7, 0.2, 0.0];

    impl Kick {
        fn t1() -> Self {
            Kick {
                freq_hz: 2.75,
                u_m_s: 1.9,
                kicks: 10,
                fps: 50.0,
                strips: [4, 5, 5, 6, 6, 3],
                swing: 1.0,
            }
        }

        fn a_m(&self) -> Vec<f64> {
            let mut a = vec![0.0];
            for (s, n) in self.strips.iter().enumerate() {
                let (a0, a1) = (JOINT_A_M[s], JOINT_A_M[s + 1]);
                a.extend((1..=*n).map(|i| a0 + (a1 - a0) * i as f64 / *n as f64));
            }
            a
        }

        fn segments(&self) -> Vec<Segment> {
            let mut first = 0;
            SEGMENT_NAMES
                .iter()
                .zip(self.strips)
                .map(|(name, n)| {
                    first += n;
                    Segment::new(name, first - n, first)
                })
                .collect()
        }

        fn depth_m(&self) -> Vec<f64> {
            self.a_m()
                .iter()
                .map(|&a| {
                    let j = JOINT_A_M.partition_point(|&k| k <= a).clamp(1, 6) - 1;
                    let f = (a - JOINT_A_M[j]) / (JOINT_A_M[j + 1] - JOINT_A_M[j]);
                    JOINT_DEPTH_M[j] + f * (JOINT_DEPTH_M[j + 1] - JOINT_DEPTH_M[j])
                })
                .collect()
        }

        fn times(&self) -> Vec<f64> {
            let duration = self.kicks as f64 / self.freq_hz;
            let frames = (duration * self.fps).round() as usize + 1;
            linspace(0.0, duration, frames)
        }

        /// Point positions at time `t` for the parametric positions `a_m`.
        fn pose(&self, a_m: &[f64], t: f64) -> (Vec<f64>, Vec<f64>) {
            let omega = 2.0 * PI * self.freq_hz;
            let n = a_m.len();
            let (mut x, mut z) = (vec![0.0; n], vec![0.0; n]);
            x[n - 1] = self.u_m_s * t;
            z[n - 1] = 0.03 * (omega * t).sin();
            for j in (0..n - 1).rev() {
                let mid = (a_m[j] + a_m[j + 1]) / 2.0;
                let s = JOINT_A_M.partition_point(|&k| k <= mid).clamp(1, 6) - 1;
                let theta = self.swing * SWING_RAD[s] * (omega * t - LAG_RAD[s]).sin();
                let da = a_m[j + 1] - a_m[j];
                x[j] = x[j + 1] - da * theta.cos();
                z[j] = z[j + 1] - da * theta.sin();
            }
            (x, z)
        }

        fn motion_at(&self, t_s: &[f64]) -> BodyMotion {
            let a_m = self.a_m();
            let (x_m, z_m) = t_s.iter().map(|&t| self.pose(&a_m, t)).unzip();
            BodyMotion {
                t_s: t_s.to_vec(),
                a_m,
                x_m,
                z_m,
            }
        }

        fn motion(&self) -> BodyMotion {
            self.motion_at(&self.times())
        }

        fn solve(&self, settings: &LighthillSettings) -> LighthillResult {
            solve(&self.motion(), &self.depth_m(), &self.segments(), settings).unwrap()
        }
    }

    fn max_abs(v: &[f64]) -> f64 {
        v.iter().fold(0.0, |m, x| m.max(x.abs()))
    }

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
    }

    #[test]
    fn rigid_translation_gives_no_force() {
        let a = linspace(0.0, 2.0, 21);
        let t = linspace(0.0, 1.0, 26);
        let depth = depth(21, 0.3);
        // Straight and level, and straight at 20° sliding along its own axis:
        // the water has no normal velocity to carry, so w = 0 everywhere.
        let (c, s) = (20f64.to_radians().cos(), 20f64.to_radians().sin());
        for motion in [
            sampled(&a, &t, |a, t| (a + 1.8 * t, 0.4)),
            sampled(&a, &t, |a, t| ((a + 1.8 * t) * c, (a + 1.8 * t) * s - 1.0)),
        ] {
            let r = solve(&motion, &depth, &[], &LighthillSettings::default()).unwrap();
            assert!(max_abs(&r.thrust_n) < 1e-9, "{}", max_abs(&r.thrust_n));
            assert!(max_abs(&r.side_force_n) < 1e-9);
            assert!(r.strip_normal_force_n.iter().all(|f| max_abs(f) < 1e-9));
            assert!(
                (r.mean_speed_m_s - 1.8 * (motion.x_m[1][0] - motion.x_m[0][0]) / (1.8 / 25.0))
                    .abs()
                    < 1e-9
            );
            assert!(r.work_out_j.abs() < 1e-9 && r.wake_energy_j.abs() < 1e-9);
            // Nothing is put into the water, so there is no efficiency.
            assert_eq!(r.froude_efficiency, None);
            assert_eq!(r.caveats, vec![Caveat::NoEnergyInput]);
        }
    }

    /// A straight body heaving without pitching is the V → ∞ limit of the
    /// travelling wave: T = m A² ω² / 4 and Froude efficiency 1/2.
    #[test]
    fn pure_heave_is_the_infinite_wave_speed_limit() {
        let (amp, omega, u, s) = (0.004, 2.0 * PI * 2.0, 1.2, 0.1);
        let a = linspace(0.0, 1.0, 21);
        let t = linspace(0.0, 5.0, 251);
        let motion = sampled(&a, &t, |a, t| (a + u * t, amp * (omega * t).sin()));
        let r = solve(&motion, &depth(21, s), &[], &LighthillSettings::default()).unwrap();
        let expected = added_mass_kg_m(s, RHO) * amp * amp * omega * omega / 4.0;
        assert!(
            (r.mean_thrust_n / expected - 1.0).abs() < 0.01,
            "{}",
            r.mean_thrust_n / expected
        );
        assert!((r.froude_efficiency.unwrap() - 0.5).abs() < 0.01);
    }

    #[test]
    fn mirroring_in_z_flips_side_and_normal_forces_only() {
        let kick = Kick::t1();
        let r = kick.solve(&LighthillSettings::default());
        let mut m = kick.motion();
        m.z_m.iter_mut().flatten().for_each(|z| *z = -*z);
        let f = solve(
            &m,
            &kick.depth_m(),
            &kick.segments(),
            &LighthillSettings::default(),
        )
        .unwrap();
        let scale = max_abs(&r.thrust_n);
        assert!(max_abs_diff(&r.thrust_n, &f.thrust_n) < 1e-9 * scale);
        let flipped: Vec<f64> = f.side_force_n.iter().map(|q| -q).collect();
        assert!(max_abs_diff(&r.side_force_n, &flipped) < 1e-9 * scale);
        let (p, n) = (&r.segments[0], &f.segments[0]);
        let neg: Vec<f64> = n.negative_force_n.iter().map(|v| -v).collect();
        assert!(max_abs_diff(&p.positive_force_n, &neg) < 1e-9 * scale);
        assert!((r.froude_efficiency.unwrap() - f.froude_efficiency.unwrap()).abs() < 1e-12);
    }

    #[test]
    fn swimming_towards_minus_x_gives_the_same_forces() {
        let kick = Kick::t1();
        let r = kick.solve(&LighthillSettings::default());
        let mut m = kick.motion();
        m.x_m.iter_mut().flatten().for_each(|x| *x = 7.0 - *x);
        let f = solve(
            &m,
            &kick.depth_m(),
            &kick.segments(),
            &LighthillSettings::default(),
        )
        .unwrap();
        assert_eq!((r.swim_direction, f.swim_direction), (1.0, -1.0));
        let scale = max_abs(&r.thrust_n);
        assert!(max_abs_diff(&r.thrust_n, &f.thrust_n) < 1e-9 * scale);
        assert!(max_abs_diff(&r.side_force_n, &f.side_force_n) < 1e-9 * scale);
        assert!((r.mean_speed_m_s - f.mean_speed_m_s).abs() < 1e-12);
        assert!(r.mean_speed_m_s > 1.8);
    }

    #[test]
    fn shifting_the_origin_changes_nothing() {
        let kick = Kick::t1();
        let r = kick.solve(&LighthillSettings::default());
        let mut m = kick.motion();
        m.x_m.iter_mut().flatten().for_each(|x| *x += 12.5);
        m.z_m.iter_mut().flatten().for_each(|z| *z -= 1.5);
        m.t_s.iter_mut().for_each(|t| *t += 100.0);
        let f = solve(
            &m,
            &kick.depth_m(),
            &kick.segments(),
            &LighthillSettings::default(),
        )
        .unwrap();
        let scale = max_abs(&r.thrust_n);
        assert!(max_abs_diff(&r.thrust_n, &f.thrust_n) < 1e-6 * scale);
        assert!(max_abs_diff(&r.side_force_n, &f.side_force_n) < 1e-6 * scale);
    }

    /// Reversing time turns the kick into a body sliding backwards with a
    /// headward wave: eq. 4.10's tail term is even in time and the momentum
    /// term averages to the same boundary value, so the mean thrust is the
    /// same; the speed is negative, so there is no efficiency.
    #[test]
    fn time_reversal_keeps_mean_thrust_and_flags_backward_speed() {
        let kick = Kick::t1();
        let r = kick.solve(&LighthillSettings::default());
        let times = kick.times();
        let end = *times.last().unwrap();
        let mut m = kick.motion_at(&times.iter().map(|t| end - t).collect::<Vec<_>>());
        m.t_s = times;
        let f = solve(
            &m,
            &kick.depth_m(),
            &kick.segments(),
            &LighthillSettings::default(),
        )
        .unwrap();
        assert!((f.mean_thrust_n - r.mean_thrust_n).abs() < 1e-9 * r.peak_thrust_n);
        assert!((f.mean_speed_m_s + r.mean_speed_m_s).abs() < 1e-9);
        assert_eq!(f.froude_efficiency, None);
        assert!(matches!(f.caveats[0], Caveat::NoForwardSpeed { .. }));
    }

    /// Largest |a − b| over the samples at least `edge_s` from either end.
    fn interior_diff(t_s: &[f64], a: &[f64], b: &[f64], edge_s: f64) -> f64 {
        let (t0, t1) = (t_s[0] + edge_s, t_s[t_s.len() - 1] - edge_s);
        t_s.iter()
            .zip(a.iter().zip(b))
            .filter(|(t, _)| **t >= t0 && **t <= t1)
            .fold(0.0, |m, (_, (x, y))| m.max((x - y).abs()))
    }

    /// 50 fps video (18 frames per kick), uniform or with jittered frame
    /// times, against the same kinematics at 1000 fps.
    #[test]
    fn frame_rate_and_jittered_frame_times() {
        let set = LighthillSettings::default();
        let truth = Kick {
            fps: 1000.0,
            ..Kick::t1()
        }
        .solve(&set);
        let kick = Kick::t1();
        let uniform = kick.solve(&set);
        // Jitter every inner frame by up to ±30 % of the frame interval, as
        // webcam timestamps do; the body is sampled at the true times.
        let mut times = kick.times();
        let dt = times[1] - times[0];
        let n = times.len();
        for (i, t) in times.iter_mut().enumerate().take(n - 1).skip(1) {
            *t += 0.3 * dt * (((i * 7919) % 13) as f64 / 6.0 - 1.0);
        }
        let jittered = solve(
            &kick.motion_at(&times),
            &kick.depth_m(),
            &kick.segments(),
            &set,
        )
        .unwrap();
        let natural = kick.solve(&LighthillSettings {
            time_spline: SplineKind::CubicNatural,
            ..Default::default()
        });
        let peak = truth.peak_thrust_n;
        for (name, r) in [
            ("uniform", &uniform),
            ("jittered", &jittered),
            ("natural", &natural),
        ] {
            assert_eq!(r.t_s.len(), truth.t_s.len());
            let mean = r.mean_thrust_n / truth.mean_thrust_n - 1.0;
            let inner = interior_diff(&r.t_s, &r.thrust_n, &truth.thrust_n, 0.1) / peak;
            let all = max_abs_diff(&r.thrust_n, &truth.thrust_n) / peak;
            let eta = r.froude_efficiency.unwrap() - truth.froude_efficiency.unwrap();
            println!(
                "{name:8}: mean thrust {:+.3} %, largest error {:.2} % of peak ({:.2} % beyond 0.1 s from the ends), efficiency {eta:+.4}",
                100.0 * mean,
                100.0 * all,
                100.0 * inner
            );
            assert!(
                mean.abs() < 0.01 && inner < 0.03 && eta.abs() < 0.005,
                "{name}"
            );
            if name != "natural" {
                assert!(all < 0.15, "{name}");
            } else {
                // Zero curvature forced at the ends: a spike of the order of
                // the whole peak thrust at both ends of the record.
                assert!(all > 0.5);
            }
        }
        let coarse_grid = kick.solve(&LighthillSettings {
            resample_hz: 250.0,
            ..Default::default()
        });
        let d_grid = coarse_grid.mean_thrust_n / uniform.mean_thrust_n - 1.0;
        println!(
            "250 Hz grid vs 500 Hz: mean thrust {:+.4} %",
            100.0 * d_grid
        );
        assert!(d_grid.abs() < 1e-3);
    }

    /// A large-amplitude smooth (fish-like) wave, inextensible by chaining
    /// strips: the mean thrust must settle as the strips get finer.
    #[test]
    fn converges_with_strips_on_a_smooth_large_amplitude_wave() {
        let (len, freq, u) = (1.0, 2.0, 0.8);
        let omega = 2.0 * PI * freq;
        let k = 2.0 * PI / 0.9;
        let t = linspace(0.0, 5.0, 251);
        let mean = |n: usize| {
            let a = linspace(0.0, len, n);
            let mut x_m = Vec::new();
            let mut z_m = Vec::new();
            for &t in &t {
                // Tangent angle up to 0.6 rad at the tail, growing tailward.
                let (mut x, mut z) = (vec![u * t; n], vec![0.0; n]);
                for j in (0..n - 1).rev() {
                    let mid = (a[j] + a[j + 1]) / 2.0;
                    let theta = 0.6 * (1.0 - mid / len).powi(2) * (k * mid + omega * t).sin();
                    x[j] = x[j + 1] - (a[j + 1] - a[j]) * theta.cos();
                    z[j] = z[j + 1] - (a[j + 1] - a[j]) * theta.sin();
                }
                x_m.push(x);
                z_m.push(z);
            }
            let motion = BodyMotion {
                t_s: t.clone(),
                a_m: a.clone(),
                x_m,
                z_m,
            };
            let depth: Vec<f64> = a.iter().map(|a| 0.05 + 0.1 * a).collect();
            solve(&motion, &depth, &[], &LighthillSettings::default())
                .unwrap()
                .mean_thrust_n
        };
        let (t21, t41, t161) = (mean(21), mean(41), mean(161));
        println!(
            "smooth wave: mean thrust {t21:.3} / {t41:.3} / {t161:.3} N with 20 / 40 / 160 strips"
        );
        assert!(t161 > 0.0);
        assert!((t41 / t161 - 1.0).abs() < 0.02 && (t21 / t161 - 1.0).abs() < 0.05);
    }

    #[test]
    fn segment_forces_add_up() {
        let kick = Kick::t1();
        let r = kick.solve(&LighthillSettings::default());
        let n_t = r.t_s.len();
        // Segments cover the body: their thrust sums to T at every instant.
        for k in 0..n_t {
            let sum: f64 = r.segments.iter().map(|s| s.thrust_n[k]).sum();
            assert!((sum - r.thrust_n[k]).abs() < 1e-9 * r.peak_thrust_n);
        }
        let shares: f64 = r.segments.iter().map(|s| s.thrust_share.unwrap()).sum();
        assert!((shares - 1.0).abs() < 1e-9);
        for (seg, spec) in r.segments.iter().zip(kick.segments()) {
            let (lo, hi) = (kick.a_m()[spec.first_point], kick.a_m()[spec.last_point]);
            for k in 0..n_t {
                let net: f64 = spec.strips().map(|i| r.strip_normal_force_n[i][k]).sum();
                let split = seg.positive_force_n[k] + seg.negative_force_n[k];
                assert!((net - split).abs() < 1e-9 * r.peak_thrust_n);
                assert!(seg.positive_force_n[k] >= 0.0 && seg.negative_force_n[k] <= 0.0);
                assert_eq!(
                    seg.positive_centre_a_m[k].is_some(),
                    seg.positive_force_n[k] > 0.0
                );
                for c in [seg.positive_centre_a_m[k], seg.negative_centre_a_m[k]]
                    .into_iter()
                    .flatten()
                {
                    assert!(
                        c >= lo && c <= hi,
                        "{} centre {c} outside {lo}..{hi}",
                        seg.name
                    );
                }
            }
        }
        // A rigid foot: its centre of effort is where a linear w profile
        // puts it, never beyond the toes.
        assert!(
            r.segments[0]
                .positive_centre_a_m
                .iter()
                .flatten()
                .all(|c| *c <= 0.25)
        );
    }

    #[test]
    fn restripping_a_body_of_straight_segments_changes_little() {
        let kick = Kick::t1();
        let r = kick.solve(&LighthillSettings::default());
        let motion = kick.motion();
        let coarse = Kick {
            strips: [1, 1, 1, 1, 1, 1],
            ..Kick::t1()
        };
        let (m1, d1) = motion.restrip(&kick.depth_m(), &coarse.a_m()).unwrap();
        // Joints only: one strip per segment, so the tail tangent is the foot.
        let f = solve(&m1, &d1, &coarse.segments(), &LighthillSettings::default()).unwrap();
        let tail = mean_uniform(&f.tail_thrust_n) / mean_uniform(&r.tail_thrust_n) - 1.0;
        assert!(tail.abs() < 1e-6, "{tail}");
        let fine = Kick {
            strips: [8, 10, 10, 12, 12, 6],
            ..Kick::t1()
        };
        let (m2, d2) = motion.restrip(&kick.depth_m(), &fine.a_m()).unwrap();
        let g = solve(&m2, &d2, &fine.segments(), &LighthillSettings::default()).unwrap();
        let d_fine = g.mean_thrust_n / r.mean_thrust_n - 1.0;
        let d_coarse = f.mean_thrust_n / r.mean_thrust_n - 1.0;
        println!(
            "restrip: 6 strips {:+.2} %, 60 strips {:+.3} % mean thrust vs 29 strips",
            100.0 * d_coarse,
            100.0 * d_fine
        );
        assert!(d_fine.abs() < 0.01);
    }

    #[test]
    fn placing_a_hand_fixed_body_in_the_pool() {
        let kick = Kick::t1();
        let global = kick.motion();
        let last = global.points() - 1;
        let mut local = global.clone();
        for row in &mut local.x_m {
            let hand = row[last];
            row.iter_mut().for_each(|x| *x -= hand - 0.3);
        }
        let placed = local
            .placed_in_pool(&SwimSpeed::Constant { speed_m_s: 1.9 })
            .unwrap();
        for (a, b) in placed.x_m.iter().flatten().zip(global.x_m.iter().flatten()) {
            assert!((a - b).abs() < 1e-12);
        }
        // A measured speed that is constant places it the same way.
        let t: Vec<f64> = linspace(-0.1, 4.0, 1026);
        let measured = SwimSpeed::Measured {
            t_s: t.clone(),
            speed_m_s: vec![1.9; t.len()],
        };
        let placed2 = local.placed_in_pool(&measured).unwrap();
        for (a, b) in placed2
            .x_m
            .iter()
            .flatten()
            .zip(global.x_m.iter().flatten())
        {
            assert!((a - b).abs() < 1e-9);
        }
        let settings = LighthillSettings {
            speed: measured,
            ..Default::default()
        };
        let r = solve(&placed2, &kick.depth_m(), &kick.segments(), &settings).unwrap();
        let c = kick.solve(&LighthillSettings {
            speed: SwimSpeed::Constant { speed_m_s: 1.9 },
            ..Default::default()
        });
        assert!((r.work_out_j / c.work_out_j - 1.0).abs() < 1e-6);
        assert!(local.placed_in_pool(&SwimSpeed::BodyMean).is_err());
    }

    #[test]
    fn zero_speed_leaves_forces_but_no_efficiency() {
        let kick = Kick::t1();
        let r = kick.solve(&LighthillSettings {
            speed: SwimSpeed::Constant { speed_m_s: 0.0 },
            ..Default::default()
        });
        assert!(r.mean_thrust_n > 0.0);
        assert_eq!(r.work_out_j, 0.0);
        assert_eq!(r.froude_efficiency, None);
        assert_eq!(r.wake_fraction, None);
        assert_eq!(
            r.caveats,
            vec![Caveat::NoForwardSpeed {
                mean_speed_m_s: 0.0
            }]
        );
    }

    #[test]
    fn degenerate_input_is_an_error_not_a_panic() {
        use LighthillError as E;
        let kick = Kick::t1();
        let good = kick.motion();
        let depth = kick.depth_m();
        let segs = kick.segments();
        let set = LighthillSettings::default();
        let run = |m: &BodyMotion, d: &[f64], s: &[Segment], st: &LighthillSettings| {
            solve(m, d, s, st).err()
        };

        let mut m = good.clone();
        m.z_m[5][3] = f64::NAN;
        assert_eq!(
            run(&m, &depth, &segs, &set),
            Some(E::NonFinitePoint { frame: 5, point: 3 })
        );
        let two = BodyMotion {
            t_s: good.t_s.clone(),
            a_m: vec![0.0, 1.0],
            x_m: good.x_m.iter().map(|r| r[..2].to_vec()).collect(),
            z_m: good.z_m.iter().map(|r| r[..2].to_vec()).collect(),
        };
        assert_eq!(run(&two, &depth[..2], &[], &set), Some(E::TooFewPoints(2)));
        let short = BodyMotion {
            t_s: good.t_s[..3].to_vec(),
            a_m: good.a_m.clone(),
            x_m: good.x_m[..3].to_vec(),
            z_m: good.z_m[..3].to_vec(),
        };
        assert_eq!(run(&short, &depth, &segs, &set), Some(E::TooFewFrames(3)));
        let mut m = good.clone();
        m.x_m.pop();
        assert!(matches!(
            run(&m, &depth, &segs, &set),
            Some(E::LengthMismatch { .. })
        ));
        let mut m = good.clone();
        m.z_m[2].pop();
        assert!(matches!(
            run(&m, &depth, &segs, &set),
            Some(E::FramePoints { frame: 2, .. })
        ));
        assert!(matches!(
            run(&good, &depth[1..], &segs, &set),
            Some(E::LengthMismatch {
                what: "depth_m",
                ..
            })
        ));
        let mut d = depth.clone();
        d[4] = -0.1;
        assert_eq!(
            run(&good, &d, &segs, &set),
            Some(E::InvalidDepth { point: 4 })
        );
        let mut m = good.clone();
        m.t_s[7] = m.t_s[6];
        assert_eq!(
            run(&m, &depth, &segs, &set),
            Some(E::NotIncreasing {
                what: "t_s",
                index: 7
            })
        );
        let mut m = good.clone();
        m.a_m.swap(1, 2);
        assert!(matches!(
            run(&m, &depth, &segs, &set),
            Some(E::NotIncreasing { what: "a_m", .. })
        ));
        // Two points on top of each other: no tangent.
        let mut m = good.clone();
        for (xr, zr) in m.x_m.iter_mut().zip(&mut m.z_m) {
            xr[10] = xr[9];
            zr[10] = zr[9];
        }
        assert!(matches!(
            run(&m, &depth, &segs, &set),
            Some(E::DegenerateStrip { strip: 9, .. })
        ));
        // A body standing on end has no swimming direction.
        let a = linspace(0.0, 2.0, 5);
        let t = linspace(0.0, 1.0, 6);
        let upright = sampled(&a, &t, |a, t| (t, a));
        assert_eq!(
            run(&upright, &[0.1; 5], &[], &set),
            Some(E::NoSwimDirection)
        );
        for bad in [
            LighthillSettings {
                rho_kg_m3: 0.0,
                ..Default::default()
            },
            LighthillSettings {
                resample_hz: f64::NAN,
                ..Default::default()
            },
            LighthillSettings {
                resample_hz: 1e12,
                ..Default::default()
            },
            LighthillSettings {
                speed: SwimSpeed::Constant {
                    speed_m_s: f64::INFINITY,
                },
                ..Default::default()
            },
        ] {
            assert!(
                matches!(
                    run(&good, &depth, &segs, &bad),
                    Some(E::InvalidSetting { .. })
                ),
                "{bad:?}"
            );
        }
        let measured = LighthillSettings {
            speed: SwimSpeed::Measured {
                t_s: vec![0.0, 1.0, 2.0],
                speed_m_s: vec![1.0; 3],
            },
            ..Default::default()
        };
        assert!(matches!(
            run(&good, &depth, &segs, &measured),
            Some(E::SpeedSeriesTooShort { .. })
        ));
        let mismatch = LighthillSettings {
            speed: SwimSpeed::Measured {
                t_s: vec![0.0, 1.0, 2.0],
                speed_m_s: vec![1.0; 2],
            },
            ..Default::default()
        };
        assert!(matches!(
            run(&good, &depth, &segs, &mismatch),
            Some(E::LengthMismatch { .. })
        ));
        for bad in [
            vec![Segment::new("backwards", 5, 2)],
            vec![Segment::new("past the head", 20, 40)],
            vec![Segment::new("a", 0, 5), Segment::new("b", 4, 8)],
        ] {
            assert!(matches!(
                run(&good, &depth, &bad, &set),
                Some(E::InvalidSegment { .. })
            ));
        }
        // Errors read as plain sentences.
        assert_eq!(
            E::TooFewFrames(3).to_string(),
            "at least 4 frames are needed, got 3"
        );
    }

    #[test]
    fn endpoint_weights_differentiate_cubics_exactly() {
        let w = endpoint_derivative_weights(&[0.0, 0.5, 1.0, 1.5]);
        let expected = [-11.0 / 3.0, 6.0, -3.0, 2.0 / 3.0];
        for (a, b) in w.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12);
        }
        let d = [0.2, 0.3, 0.45, 0.9];
        let w = endpoint_derivative_weights(&d);
        let f = |x: f64| 1.0 - 2.0 * x + 3.0 * x * x - 0.7 * x.powi(3);
        let df = |x: f64| -2.0 + 6.0 * x - 2.1 * x * x;
        let approx: f64 = w.iter().zip(d).map(|(c, x)| c * f(x)).sum();
        assert!((approx - df(0.2)).abs() < 1e-10);
    }

    /// Timing and headline numbers of a thesis-sized run (10 kicks at
    /// 2.75 Hz, 50 fps video, 30 strips, 500 Hz grid):
    /// `cargo test --release -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn timing_of_a_ten_kick_run() {
        let kick = Kick::t1();
        let motion = kick.motion();
        let (depth, segments) = (kick.depth_m(), kick.segments());
        let settings = LighthillSettings::default();
        let mut result = None;
        let runs = 20;
        let start = std::time::Instant::now();
        for _ in 0..runs {
            result = Some(solve(&motion, &depth, &segments, &settings).unwrap());
        }
        let per_run = start.elapsed().as_secs_f64() / runs as f64;
        let r = result.unwrap();
        println!(
            "{} frames x {} points -> {} samples x {} strips: {:.2} ms per solve",
            motion.frames(),
            motion.points(),
            r.t_s.len(),
            r.strip_a_m.len(),
            1e3 * per_run
        );
        println!(
            "mean thrust {:.1} N, peak {:.1} N, peak |Q| {:.1} N, U {:.2} m/s, W_O {:.1} J, \
             wake {:.1} J, Froude efficiency {:.3}",
            r.mean_thrust_n,
            r.peak_thrust_n,
            r.peak_side_force_n,
            r.mean_speed_m_s,
            r.work_out_j,
            r.wake_energy_j,
            r.froude_efficiency.unwrap_or(f64::NAN)
        );
        for s in &r.segments {
            let peak_pos = s.positive_force_n.iter().copied().fold(0.0, f64::max);
            println!(
                "  {:6} share of thrust {:+7.2} %, mean {:+8.2} N, peak positive normal force {:7.1} N",
                s.name,
                100.0 * s.thrust_share.unwrap_or(f64::NAN),
                s.mean_thrust_n,
                peak_pos
            );
        }
        let mut frac_stretch = 0.0_f64;
        for row in motion.x_m.iter().zip(&motion.z_m) {
            for j in 0..motion.points() - 1 {
                let len = (row.0[j + 1] - row.0[j]).hypot(row.1[j + 1] - row.1[j]);
                frac_stretch =
                    frac_stretch.max((len / (motion.a_m[j + 1] - motion.a_m[j]) - 1.0).abs());
            }
        }
        let toe_amp = motion
            .z_m
            .iter()
            .map(|r| r[0])
            .fold(f64::NEG_INFINITY, f64::max)
            - motion
                .z_m
                .iter()
                .map(|r| r[0])
                .fold(f64::INFINITY, f64::min);
        println!("toe peak-to-peak {toe_amp:.2} m, largest strip stretch {frac_stretch:.1e}");
    }

    /// Power of a load series applied at moving points: the points'
    /// velocity by central differences on the uniform grid (the splines'
    /// kinematics, error O(dt²)); integrated by the trapezoid over the
    /// interior samples, J.
    fn work_at_points(t_s: &[f64], force: &[[f64; 2]], point: &[[f64; 2]]) -> f64 {
        let n = t_s.len();
        let p: Vec<f64> = (1..n - 1)
            .map(|k| {
                let h = t_s[k + 1] - t_s[k - 1];
                let v = [
                    (point[k + 1][0] - point[k - 1][0]) / h,
                    (point[k + 1][1] - point[k - 1][1]) / h,
                ];
                force[k][0] * v[0] + force[k][1] * v[1]
            })
            .collect();
        let dt = t_s[1] - t_s[0];
        p.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dt).sum()
    }

    /// The applied load set (strip forces with their convective part and
    /// the trailing-edge term) adds up to eq. 4.10's (T, Q) at every sample,
    /// whichever way the body swims (only rounding may differ).
    #[test]
    fn applied_loads_add_up_to_thrust_and_side_force() {
        let kick = Kick::t1();
        let motion = kick.motion();
        let mut mirrored = motion.clone();
        for row in &mut mirrored.x_m {
            row.iter_mut().for_each(|x| *x = -*x);
        }
        for m in [motion, mirrored] {
            let r = solve(
                &m,
                &kick.depth_m(),
                &kick.segments(),
                &LighthillSettings::default(),
            )
            .unwrap();
            let mut worst: f64 = 0.0;
            for k in 0..r.t_s.len() {
                let (mut fx, mut fz) =
                    (r.trailing_edge_force_n[k][0], r.trailing_edge_force_n[k][1]);
                for s in &r.strip_force_n {
                    fx += s[k][0];
                    fz += s[k][1];
                }
                worst = worst
                    .max((fx - r.swim_direction * r.thrust_n[k]).abs())
                    .max((fz - r.side_force_n[k]).abs());
            }
            assert!(worst < 1e-9 * r.peak_thrust_n, "{worst} N");
            // The loads sit on the body: toe point and strip centres.
            let last = m.frames() - 1;
            let toe = [m.x_m[last][0], m.z_m[last][0]];
            let at = r.toe_point_m[r.t_s.len() - 1];
            assert!((toe[0] - at[0]).abs() < 1e-9 && (toe[1] - at[1]).abs() < 1e-9);
        }
    }

    /// Lighthill's energy balance for the applied loads: their power on the
    /// body is `−d/dt Σ ½ m w² Δa − ½ m w² u|_{a=0}` (docs), so over whole
    /// cycles the reactive loads take the wake energy out of the body and no
    /// more; the drag takes `∫ D U`, which is `W_O` at constant speed. The
    /// normal strip forces alone do no net work (an exact time derivative),
    /// the defect of the earlier load set. Tolerance 3 %: the discrete body
    /// (straight strips with kinks at the joints, point-wise convective
    /// fluxes) satisfies the continuous identity only to O(Δa); the
    /// finite-difference velocities add O(dt²).
    #[test]
    fn reactive_loads_take_out_the_wake_energy_over_whole_cycles() {
        let kick = Kick::t1();
        let r = kick.solve(&LighthillSettings::default());
        let mut reactive = work_at_points(&r.t_s, &r.trailing_edge_force_n, &r.toe_point_m);
        let mut normal_only = 0.0;
        let mut drag = 0.0;
        let d = r.drag.as_ref().unwrap();
        let a_m = kick.a_m();
        let poses: Vec<(Vec<f64>, Vec<f64>)> = r.t_s.iter().map(|&t| kick.pose(&a_m, t)).collect();
        for (i, (f, p)) in r.strip_force_n.iter().zip(&r.strip_centre_m).enumerate() {
            reactive += work_at_points(&r.t_s, f, p);
            // The normal strip force along the strip's normal (the
            // analytic pose's; the splines' differs by far less than 1 %).
            let fn_vec: Vec<[f64; 2]> = poses
                .iter()
                .enumerate()
                .map(|(k, (x, z))| {
                    let (dx, dz) = (x[i + 1] - x[i], z[i + 1] - z[i]);
                    let l = dx.hypot(dz);
                    let f = r.strip_normal_force_n[i][k];
                    [-f * dz / l, f * dx / l]
                })
                .collect();
            normal_only += work_at_points(&r.t_s, &fn_vec, p);
            let fd: Vec<[f64; 2]> = d
                .drag_n
                .iter()
                .map(|v| {
                    [
                        v * d.strip_share[i] * d.direction[0],
                        v * d.strip_share[i] * d.direction[1],
                    ]
                })
                .collect();
            drag += work_at_points(&r.t_s, &fd, p);
        }
        let wake = r.wake_energy_j;
        println!(
            "reactive load work {reactive:.2} J vs −wake energy {:.2} J ({:+.2} %); normal forces alone {normal_only:.2} J; drag work {drag:.2} J vs −W_O {:.2} J; mean drag {:.2} N = mean thrust {:.2} N",
            -wake,
            (reactive / -wake - 1.0) * 100.0,
            -r.work_out_j,
            d.mean_drag_n,
            r.mean_thrust_n
        );
        assert!((reactive / -wake - 1.0).abs() < 0.03);
        assert!(normal_only.abs() < 0.02 * wake);
        assert!((drag / -r.work_out_j - 1.0).abs() < 0.01);
        assert!((d.mean_drag_n / r.mean_thrust_n - 1.0).abs() < 1e-12);
    }

    /// Issue 11, point 6: at 50 fps the momentum term's mean is exactly
    /// −ΔG / duration. On large-amplitude kicks (toe amplitude 0.15–0.3 m)
    /// the reported mean at the default 500 Hz grid matches the trapezoid
    /// mean of the same equation on a 40 kHz grid within 0.1 % (the fine
    /// grid's own quadrature error is far below that), and so does the
    /// useful work.
    #[test]
    fn mean_thrust_has_no_quadrature_bias_on_large_amplitude_waves() {
        for (swing, jitter) in [
            (0.45, false),
            (0.6, false),
            (0.8, false),
            (0.6, true),
            (0.8, true),
        ] {
            let kick = Kick {
                swing,
                kicks: 4,
                ..Kick::t1()
            };
            // Jittered frame times (±30 % of a frame, as webcams stamp them)
            // put the spline's knots between grid samples.
            let mut times = kick.times();
            if jitter {
                let dt = times[1] - times[0];
                let n = times.len();
                for (i, t) in times.iter_mut().enumerate().take(n - 1).skip(1) {
                    *t += 0.3 * dt * (((i * 7919) % 13) as f64 / 6.0 - 1.0);
                }
            }
            let motion = kick.motion_at(&times);
            let run = |resample_hz: f64| {
                let set = LighthillSettings {
                    resample_hz,
                    ..Default::default()
                };
                solve(&motion, &kick.depth_m(), &kick.segments(), &set).unwrap()
            };
            let (r, fine) = (run(500.0), run(40_000.0));
            let toe: Vec<f64> = kick.motion().z_m.iter().map(|z| z[0]).collect();
            let amp = (toe.iter().cloned().fold(f64::MIN, f64::max)
                - toe.iter().cloned().fold(f64::MAX, f64::min))
                / 2.0;
            let fine_mean = mean_uniform(&fine.thrust_n);
            let fine_work =
                mean_uniform(&fine.useful_power_w) * (fine.t_s[fine.t_s.len() - 1] - fine.t_s[0]);
            let coarse_trapezoid = mean_uniform(&r.thrust_n);
            println!(
                "toe amplitude {amp:.3} m, jitter {jitter}: exact mean {:.4} N, 40 kHz trapezoid {fine_mean:.4} N ({:+.4} %), 500 Hz trapezoid {:+.4} %; W_O {:+.4} %",
                r.mean_thrust_n,
                (r.mean_thrust_n / fine_mean - 1.0) * 100.0,
                (coarse_trapezoid / fine_mean - 1.0) * 100.0,
                (r.work_out_j / fine_work - 1.0) * 100.0,
            );
            assert!((0.14..0.31).contains(&amp), "{amp}");
            assert!((r.mean_thrust_n / fine_mean - 1.0).abs() < 1e-3);
            assert!((r.work_out_j / fine_work - 1.0).abs() < 1e-3);
        }
    }
}
