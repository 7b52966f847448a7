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
//!
//! Files: this one the inputs, settings, results and errors; `motion.rs`
//! the body's motion (checks, restriping, placing it in the pool);
//! `forces.rs` the solution of eq. 4.10, [`elongated_body_forces`].

use std::f64::consts::PI;
use std::ops::Range;

use thiserror::Error;

use crate::analysis::quintic::SplineKind;
use crate::analysis::spline::SplineError;

mod forces;
mod motion;
#[cfg(test)]
mod tests;

pub use forces::elongated_body_forces;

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
