//! Per-frame muscle recruitment (AnyBody-style inverse dynamics).
//!
//! Each frame gives the joint moments `d` (N·m, one per degree of freedom),
//! the moment-arm matrix `C` (m, `n_dof × n_muscles`, so that `C f = d` is
//! moment equilibrium) and the current muscle strengths `N_i` (N, thesis
//! eq. 4.5). Recruitment finds muscle forces `f_i ≥ 0`.
//!
//! Criteria (`docs/recruitment.md` has the cone programs as posed):
//!
//! * [`Criterion::MinMax`] (default): minimise `β` subject to `C f = d`,
//!   `0 ≤ f_i ≤ β N_i` — a linear program. A small quadratic tie-break
//!   `ε/2 Σ a_i²` ([`RecruitmentSettings::minmax_tie_break_weight`]) makes the
//!   non-critical muscles' forces unique (the least-norm point of the optimal
//!   face, for ε below a problem-dependent threshold).
//! * [`Criterion::Polynomial`]: minimise `Σ (f_i/N_i)^p`, `p ≥ 1` (AnyBody's
//!   default `p = 3`), posed as minimising the p-norm `‖a‖_p` with 3-d power
//!   cones (same minimiser, far better scaled for large `p`).
//!
//! Everything works in activities `a_i = f_i / N_i` with `M = C diag(N)`.
//!
//! Solve path per frame:
//! 1. `d = 0` → all forces zero. A dof whose needed moment has a sign no
//!    muscle can produce (or that exceeds capacity under an activity bound)
//!    goes straight to step 4.
//! 2. Warm start (default on): Newton refinement (below) started from the
//!    previous frame's solution and equilibrium multipliers. If it
//!    converges, the KKT conditions hold to round-off and clarabel is not
//!    run at all.
//! 3. Clarabel on the cone program, then Newton refinement started from
//!    clarabel's primal and dual solution. Interior-point activities are
//!    only good to roughly the square root of the tolerance for these flat
//!    objectives (1e-4 relative for non-critical min/max muscles at 1e-10);
//!    the refinement makes them exact. Min/max: semismooth Newton on the
//!    concave dual of the tie-broken problem (closed-form water filling for
//!    `a(λ)`). Polynomial: infeasible-start primal–dual Newton on the KKT
//!    system with an active set. If refinement is off or fails, a weighted
//!    least-norm correction ("balance polish") still makes `C f = d` hold to
//!    round-off.
//! 4. Infeasible frames do not fail: an elastic problem with slack moments
//!    `C f + r = d` minimises `w Σ_j |r_j| / S_j` plus the criterion, and
//!    the outcome is flagged [`RecruitmentStatus::Infeasible`] with the unmet
//!    moment per dof (balance polish only, no refinement).

//!
//! Files: this one holds the API types; [`Recruiter`] (`recruiter.rs`) runs
//! the solve path above; `formulation.rs` poses the cone programs for
//! clarabel; `refine.rs` holds the Newton refinements and the min/max
//! certificate; `dense.rs` the row-major helpers and the balance polish;
//! `simplex.rs` an independent min/max solver for checking.

use serde::{Deserialize, Serialize};
use thiserror::Error;

mod dense;
mod formulation;
mod recruiter;
mod refine;
mod simplex;
#[cfg(test)]
mod tests;

pub use recruiter::Recruiter;
pub use refine::MINMAX_CERT_REL;
pub use simplex::minmax_simplex;

/// Largest polynomial power accepted (power cones with `α = 1/p` get
/// numerically harder as `p` grows).
pub const MAX_POLYNOMIAL_POWER: f64 = 100.0;

/// Recruitment criterion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// Minimise the largest activity `β = max f_i / N_i` (an LP).
    #[default]
    MinMax,
    /// Minimise `Σ (f_i / N_i)^p` with `p =` [`RecruitmentSettings::polynomial_power`].
    Polynomial,
}

/// Recruitment settings. All fields are plain values so the struct can be
/// stored next to a run and round-tripped through JSON; missing JSON fields
/// take their defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RecruitmentSettings {
    /// Criterion, default [`Criterion::MinMax`].
    pub criterion: Criterion,
    /// Power `p` of the polynomial criterion (dimensionless, `1 ≤ p ≤ 100`),
    /// default 3 (AnyBody's default). Ignored for min/max.
    pub polynomial_power: f64,
    /// Optional upper bound on every activity `f_i / N_i` (dimensionless,
    /// positive), default `None` (unbounded, as AnyBody). When the bound makes
    /// the frame infeasible the shortfall appears as unmet moment.
    pub max_activity: Option<f64>,
    /// Weight `w` on the unmet moment in the elastic (infeasible-frame)
    /// problem, applied to `Σ_j |r_j| / S_j` where `S_j = Σ_i |C_ji| N_i`
    /// (N·m, floored at 1 N·m) is dof `j`'s moment with every muscle fully
    /// active. Dimensionless, default 1e3; it must exceed the criterion's
    /// sensitivity to normalised moment (O(1)) for the unmet moment to be
    /// the least possible.
    pub infeasibility_weight: f64,
    /// Weight `ε` of the min/max tie-break `ε/2 Σ a_i²` (dimensionless,
    /// ≥ 0), default 1e-4; 0 gives the bare LP, whose non-critical forces are
    /// then whatever the interior point method returns (and are not refined).
    pub minmax_tie_break_weight: f64,
    /// Clarabel gap and feasibility tolerance (absolute and relative),
    /// default 1e-8.
    pub tolerance: f64,
    /// Clarabel iteration limit per solve, default 200.
    pub max_iterations: u32,
    /// Refine clarabel's answer with Newton's method on the optimality
    /// conditions (KKT to round-off), default true. Not available for
    /// `p = 1` or for min/max with `minmax_tie_break_weight = 0`.
    pub refine: bool,
    /// Try the Newton refinement from the previous frame's solution before
    /// calling clarabel, default true (used only when `refine` is on). Only a
    /// [`Recruiter`] reused across frames keeps that state. It changes the
    /// speed, not the answer (agreement ~1e-11 in the tests).
    pub warm_start: bool,
    /// When refinement is off or fails, apply the weighted least-norm
    /// correction so `C f` matches the balanced moments to round-off,
    /// default true.
    pub polish: bool,
    /// Unmet moments at or below this (N·m) count as met; an elastic solve
    /// whose unmet moments are all below it reports the frame feasible.
    /// Default 1e-6 N·m.
    pub unmet_moment_tol_nm: f64,
}

impl Default for RecruitmentSettings {
    fn default() -> Self {
        Self {
            criterion: Criterion::MinMax,
            polynomial_power: 3.0,
            max_activity: None,
            infeasibility_weight: 1e3,
            minmax_tie_break_weight: 1e-4,
            tolerance: 1e-8,
            max_iterations: 200,
            refine: true,
            warm_start: true,
            polish: true,
            unmet_moment_tol_nm: 1e-6,
        }
    }
}

impl RecruitmentSettings {
    /// Polynomial-criterion settings with power `p`, otherwise defaults.
    pub fn polynomial(p: f64) -> Self {
        Self {
            criterion: Criterion::Polynomial,
            polynomial_power: p,
            ..Self::default()
        }
    }

    /// Check every field; returns the first offending one.
    pub fn validate(&self) -> Result<(), RecruitmentError> {
        let bad = |name: &'static str, reason: String| {
            Err(RecruitmentError::InvalidSettings { name, reason })
        };
        let p = self.polynomial_power;
        if self.criterion == Criterion::Polynomial
            && !(p.is_finite() && (1.0..=MAX_POLYNOMIAL_POWER).contains(&p))
        {
            return bad(
                "polynomial_power",
                format!("must be in [1, {MAX_POLYNOMIAL_POWER}], got {p}"),
            );
        }
        if let Some(m) = self.max_activity
            && !(m.is_finite() && m > 0.0)
        {
            return bad("max_activity", format!("must be finite and > 0, got {m}"));
        }
        let w = self.infeasibility_weight;
        if !(w.is_finite() && w > 0.0) {
            return bad(
                "infeasibility_weight",
                format!("must be finite and > 0, got {w}"),
            );
        }
        let e = self.minmax_tie_break_weight;
        if !(e.is_finite() && (0.0..=1.0).contains(&e)) {
            return bad(
                "minmax_tie_break_weight",
                format!("must be in [0, 1], got {e}"),
            );
        }
        let t = self.tolerance;
        if !(t.is_finite() && t > 0.0 && t <= 1e-3) {
            return bad("tolerance", format!("must be in (0, 1e-3], got {t}"));
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be >= 1".to_string());
        }
        let u = self.unmet_moment_tol_nm;
        if !(u.is_finite() && u >= 0.0) {
            return bad(
                "unmet_moment_tol_nm",
                format!("must be finite and >= 0, got {u}"),
            );
        }
        Ok(())
    }
}

/// Errors: bad input data or settings. Solver trouble is not an error; it is
/// reported as [`RecruitmentStatus::SolverFailed`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RecruitmentError {
    /// A NaN or infinite input value.
    #[error("{field}[{index}] is not finite ({value})")]
    NonFinite {
        /// Which input (`moment_arms_m` is indexed row-major).
        field: &'static str,
        /// Flat index into that input.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A muscle strength that is not strictly positive.
    #[error("strength of muscle {index} must be > 0 N, got {value}")]
    NonPositiveStrength {
        /// Muscle index.
        index: usize,
        /// The offending value (N).
        value: f64,
    },
    /// Inconsistent array sizes.
    #[error("{what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// What was being checked.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        found: usize,
    },
    /// The problem has no degree of freedom.
    #[error("the problem has no degrees of freedom")]
    NoDofs,
    /// A settings field out of range.
    #[error("invalid setting {name}: {reason}")]
    InvalidSettings {
        /// Field name.
        name: &'static str,
        /// Why.
        reason: String,
    },
    /// Clarabel refused to set the problem up (an internal bug if it happens).
    #[error("clarabel rejected the problem: {0}")]
    SolverSetup(String),
    /// JSON (de)serialisation failed.
    #[error("JSON: {0}")]
    Json(String),
}

/// One frame's recruitment problem, in a JSON-friendly layout so another
/// solver can check it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecruitmentProblem {
    /// Moment arms (m); one row per dof, one column per muscle.
    pub moment_arms_m: Vec<Vec<f64>>,
    /// Current muscle strengths `N_i` (N), all > 0.
    pub strengths_n: Vec<f64>,
    /// Joint moments `d` the muscles must balance (N·m), one per dof.
    pub joint_moments_nm: Vec<f64>,
    /// Dof names (empty, or one per dof).
    #[serde(default)]
    pub dof_names: Vec<String>,
    /// Muscle names (empty, or one per muscle).
    #[serde(default)]
    pub muscle_names: Vec<String>,
}

impl RecruitmentProblem {
    /// Number of degrees of freedom (rows of `C`).
    pub fn n_dof(&self) -> usize {
        self.joint_moments_nm.len()
    }

    /// Number of muscles (columns of `C`).
    pub fn n_muscles(&self) -> usize {
        self.strengths_n.len()
    }

    /// Check shapes and values (finite, positive strengths).
    pub fn validate(&self) -> Result<(), RecruitmentError> {
        self.check_shape()?;
        let (k, n) = (self.n_dof(), self.n_muscles());
        if !self.dof_names.is_empty() {
            check_len("dof_names", k, self.dof_names.len())?;
        }
        if !self.muscle_names.is_empty() {
            check_len("muscle_names", n, self.muscle_names.len())?;
        }
        validate_dense(
            k,
            &self.moment_arms_row_major(),
            &self.strengths_n,
            &self.joint_moments_nm,
        )
    }

    fn check_shape(&self) -> Result<(), RecruitmentError> {
        let (k, n) = (self.n_dof(), self.n_muscles());
        check_len("moment_arms_m rows", k, self.moment_arms_m.len())?;
        for row in &self.moment_arms_m {
            check_len("moment_arms_m row length", n, row.len())?;
        }
        Ok(())
    }

    /// Moment arms flattened row-major (`n_dof × n_muscles`).
    pub fn moment_arms_row_major(&self) -> Vec<f64> {
        self.moment_arms_m.iter().flatten().copied().collect()
    }

    /// Serialise to pretty JSON.
    pub fn to_json(&self) -> Result<String, RecruitmentError> {
        serde_json::to_string_pretty(self).map_err(|e| RecruitmentError::Json(e.to_string()))
    }

    /// Parse from JSON and validate.
    pub fn from_json(s: &str) -> Result<Self, RecruitmentError> {
        let p: Self = serde_json::from_str(s).map_err(|e| RecruitmentError::Json(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }
}

/// Problem, settings and outcome together: the unit written out for an
/// external cross-check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecruitmentRecord {
    /// The frame's data.
    pub problem: RecruitmentProblem,
    /// Settings used.
    pub settings: RecruitmentSettings,
    /// What this module returned.
    pub outcome: RecruitmentOutcome,
}

impl RecruitmentRecord {
    /// Serialise to pretty JSON.
    pub fn to_json(&self) -> Result<String, RecruitmentError> {
        serde_json::to_string_pretty(self).map_err(|e| RecruitmentError::Json(e.to_string()))
    }

    /// Parse from JSON (the problem is validated).
    pub fn from_json(s: &str) -> Result<Self, RecruitmentError> {
        let r: Self = serde_json::from_str(s).map_err(|e| RecruitmentError::Json(e.to_string()))?;
        r.problem.validate()?;
        Ok(r)
    }
}

/// Whether the frame could be balanced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RecruitmentStatus {
    /// `C f = d` holds (to `residual_nm`).
    Feasible,
    /// The muscles cannot produce `d`; `unmet_moment_nm` holds the shortfall
    /// and the forces are the criterion's best for the reachable moment.
    Infeasible {
        /// Largest `|unmet moment|` over the dofs (N·m).
        max_unmet_moment_nm: f64,
        /// Dof with the largest unmet moment.
        worst_dof: usize,
    },
    /// Clarabel did not converge on either problem; forces are zero and the
    /// whole `d` is reported unmet.
    SolverFailed {
        /// Clarabel's final status(es), for diagnosis.
        solver_status: String,
    },
}

/// How a frame's answer was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveMethod {
    /// `d = 0` or no muscles: answered without a solver.
    Trivial,
    /// Dual Newton from the previous frame's multipliers converged; clarabel
    /// was not run. KKT conditions hold to round-off.
    WarmStart,
    /// Clarabel, then dual Newton refinement converged (KKT to round-off).
    ClarabelRefined,
    /// Clarabel, with the balance polish only (refinement off or failed).
    Clarabel,
    /// Min/max: the tie-broken answer could not be certified exact, so the
    /// plain LP (no tie-break) was solved by clarabel, with balance polish.
    ClarabelLp,
    /// Clarabel on the elastic (slack-moment) problem, with balance polish.
    Elastic,
    /// No usable solution.
    Failed,
}

/// Result of one frame, as plain data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecruitmentOutcome {
    /// Feasible / infeasible / solver failure.
    pub status: RecruitmentStatus,
    /// How the answer was obtained.
    pub method: SolveMethod,
    /// Criterion used.
    pub criterion: Criterion,
    /// Power `p` when the criterion is polynomial.
    pub polynomial_power: Option<f64>,
    /// Muscle forces `f_i` (N), all ≥ 0.
    pub forces_n: Vec<f64>,
    /// Activities `f_i / N_i` (dimensionless).
    pub activities: Vec<f64>,
    /// Largest activity (the min/max `β`).
    pub max_activity: f64,
    /// Criterion value at the returned forces: `β` for min/max (tie-break
    /// term excluded), `Σ a_i^p` for polynomial.
    pub objective: f64,
    /// Unmet moment `r` per dof (N·m) with `C f + r = d`; zero on dofs that
    /// balance (all zero when feasible).
    pub unmet_moment_nm: Vec<f64>,
    /// Balance error `max_j |(C f + r − d)_j|` (N·m).
    pub residual_nm: f64,
    /// Clarabel iterations, summed over the solves of this frame.
    pub iterations: u32,
    /// Dual Newton iterations (warm start and refinement).
    pub newton_iterations: u32,
    /// Wall-clock time of this frame (s), setup and refinement included.
    pub solve_time_s: f64,
    /// Clarabel status of each solve run, e.g. `"Solved"` or
    /// `"PrimalInfeasible, Solved"` (primary, then elastic); `"NotRun"`.
    pub solver_status: String,
    /// Min/max only, feasible frames: a certified lower bound on the exact
    /// LP optimum `β*` (weak duality from an LP-dual-feasible `λ`), so
    /// `β*` lies in `[minmax_lower_bound, max_activity]`. `None` when no
    /// certificate was computed (polynomial, infeasible, bare LP).
    #[serde(default)]
    pub minmax_lower_bound: Option<f64>,
    /// Min/max: the tie-break weight `ε` of the returned solution (it is
    /// lowered from the setting until the certificate closes; `0` for the
    /// plain LP fallback).
    #[serde(default)]
    pub minmax_tie_break_used: Option<f64>,
}

/// One-shot convenience: validate, solve, return (no warm start).
pub fn recruit(
    problem: &RecruitmentProblem,
    settings: &RecruitmentSettings,
) -> Result<RecruitmentOutcome, RecruitmentError> {
    Recruiter::new(settings.clone())?.solve(problem)
}

// ---------------------------------------------------------------------------
// Validation helpers

fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), RecruitmentError> {
    if expected == found {
        Ok(())
    } else {
        Err(RecruitmentError::DimensionMismatch {
            what,
            expected,
            found,
        })
    }
}

fn check_finite(field: &'static str, v: &[f64]) -> Result<(), RecruitmentError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(RecruitmentError::NonFinite {
            field,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

fn validate_dense(
    k: usize,
    arms: &[f64],
    strengths: &[f64],
    moments: &[f64],
) -> Result<(), RecruitmentError> {
    if k == 0 {
        return Err(RecruitmentError::NoDofs);
    }
    let n = strengths.len();
    check_len("joint_moments_nm", k, moments.len())?;
    check_len("moment_arms_m (n_dof × n_muscles)", k * n, arms.len())?;
    check_finite("moment_arms_m", arms)?;
    check_finite("strengths_n", strengths)?;
    check_finite("joint_moments_nm", moments)?;
    if let Some(index) = strengths.iter().position(|&x| x <= 0.0) {
        return Err(RecruitmentError::NonPositiveStrength {
            index,
            value: strengths[index],
        });
    }
    Ok(())
}
