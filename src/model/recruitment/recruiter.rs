//! The per-frame solve path: warm start, clarabel, refinement, the exact
//! min/max certificate and the elastic fallback.

use super::dense::{clamp_activities, dof_scales, obviously_infeasible, polish, row_dot};
use super::formulation::{Kind, formulate, run_clarabel};
use super::refine::{
    MINMAX_CERT_REL, MINMAX_EPS_FACTOR, MINMAX_EPS_STEPS, MinMaxDual, PolyKkt, minmax_certificate,
    minmax_newton, p_norm, poly_newton, positive_sum,
};
use super::{
    Criterion, RecruitmentError, RecruitmentOutcome, RecruitmentProblem, RecruitmentSettings,
    RecruitmentStatus, SolveMethod, validate_dense,
};
use clarabel::solver::SolverStatus;
use std::time::Instant;

/// A refinement starting point (and the state kept from the last frame for
/// the warm start): activities, multipliers `λ` of `M a = d`, and `scale` —
/// the polynomial objective's `s`, or for min/max the `Σ max(0, (Mᵀλ)_i)`
/// of the last solution.
#[derive(Debug, Clone)]
pub(super) struct Warm {
    pub(super) k: usize,
    pub(super) n: usize,
    pub(super) a: Vec<f64>,
    pub(super) lambda: Vec<f64>,
    pub(super) scale: f64,
}

impl Warm {
    /// Adapt the previous frame's point to this frame's data. Polynomial
    /// (`p = Some`): scale the activities by the least-squares `c` in
    /// `M (c a) ≈ d` and the multipliers by `c^{p−1}` (so `g = (a/s)^{p−1}`
    /// still holds). Min/max (`p = None`): scale `λ` so `Σ max(0, g_i)`
    /// keeps its previous value, stored in `scale` (the water-filling level
    /// is very sensitive to it).
    fn start(mut self, m: &[f64], d: &[f64], k: usize, n: usize, p: Option<f64>) -> Self {
        let c = match p {
            Some(p) => {
                let ma: Vec<f64> = (0..k).map(|j| row_dot(m, j, n, &self.a)).collect();
                let num: f64 = ma.iter().zip(d).map(|(x, y)| x * y).sum();
                let den: f64 = ma.iter().map(|x| x * x).sum();
                let c = num / den;
                if c.is_finite() && c > 0.0 {
                    self.a.iter_mut().for_each(|x| *x *= c);
                    c.powf(p - 1.0)
                } else {
                    1.0
                }
            }
            None => self.scale / positive_sum(m, k, n, &self.lambda),
        };
        if c.is_finite() && c > 0.0 {
            self.lambda.iter_mut().for_each(|l| *l *= c);
        }
        self
    }
}

/// Reusable per-frame solver: validated settings, scratch buffers and the
/// previous frame's solution and multipliers (for the warm start). Use one
/// per run and feed frames in time order; [`Recruiter::reset`] between
/// trials. Frames of different sizes are fine (the warm start is skipped).
#[derive(Debug, Clone)]
pub struct Recruiter {
    settings: RecruitmentSettings,
    kind: Kind,
    m: Vec<f64>,
    warm: Option<Warm>,
}

impl Recruiter {
    /// Validate the settings and make a solver.
    pub fn new(settings: RecruitmentSettings) -> Result<Self, RecruitmentError> {
        settings.validate()?;
        let kind = match settings.criterion {
            Criterion::MinMax => Kind::MinMax,
            Criterion::Polynomial => {
                let p = settings.polynomial_power;
                if p == 1.0 {
                    Kind::Linear
                } else if p == 2.0 {
                    Kind::Quadratic
                } else {
                    Kind::Power(p)
                }
            }
        };
        Ok(Self {
            settings,
            kind,
            m: Vec::new(),
            warm: None,
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &RecruitmentSettings {
        &self.settings
    }

    /// Forget the warm-start state (e.g. between trials).
    pub fn reset(&mut self) {
        self.warm = None;
    }

    /// Solve one frame given as a [`RecruitmentProblem`].
    pub fn solve(
        &mut self,
        problem: &RecruitmentProblem,
    ) -> Result<RecruitmentOutcome, RecruitmentError> {
        problem.check_shape()?;
        let flat = problem.moment_arms_row_major();
        self.solve_dense(
            problem.n_dof(),
            &flat,
            &problem.strengths_n,
            &problem.joint_moments_nm,
        )
    }

    /// Solve one frame from flat data: `moment_arms_row_major` is
    /// `n_dof × n_muscles` (m, row = dof), `strengths_n` (N, > 0) and
    /// `joint_moments_nm` (N·m, length `n_dof`).
    pub fn solve_dense(
        &mut self,
        n_dof: usize,
        moment_arms_row_major: &[f64],
        strengths_n: &[f64],
        joint_moments_nm: &[f64],
    ) -> Result<RecruitmentOutcome, RecruitmentError> {
        let start = Instant::now();
        validate_dense(n_dof, moment_arms_row_major, strengths_n, joint_moments_nm)?;
        let k = n_dof;
        let n = strengths_n.len();
        let d = joint_moments_nm;

        // M = C diag(N): moment per unit activity (N·m).
        let mut m = std::mem::take(&mut self.m);
        m.clear();
        m.extend((0..k * n).map(|idx| moment_arms_row_major[idx] * strengths_n[idx % n]));
        // Each dof's row divided by its capacity S_j = Σ_i |M_ji| (N·m at
        // full activity), so every tolerance is in activity units on every
        // dof: an absolute N·m tolerance set by the largest moment would
        // leave a dof with little capacity (a weak, shortened muscle) far
        // less accurate. The solution is unchanged; unmet moments come back
        // in N·m.
        let row_s: Vec<f64> = (0..k)
            .map(|j| {
                let s: f64 = m[j * n..(j + 1) * n].iter().map(|x| x.abs()).sum();
                if s > 0.0 && s.is_finite() { s } else { 1.0 }
            })
            .collect();
        let ms: Vec<f64> = (0..k * n)
            .map(|idx| m[idx] / row_s[idx / n.max(1)])
            .collect();
        let ds: Vec<f64> = d.iter().zip(&row_s).map(|(x, s)| x / s).collect();
        let mut run = FrameRun::default();
        let result = self.solve_activities(&ms, &ds, k, n, &row_s, &mut run);
        let out = result.map(|(a, r_s, method)| {
            let r: Vec<f64> = r_s.iter().zip(&row_s).map(|(r, s)| r * s).collect();
            let mut out = self.finish(&m, d, strengths_n, a, r, method, run);
            out.solve_time_s = start.elapsed().as_secs_f64();
            out
        });
        self.m = m;
        out
    }

    /// Core: returns activities, unmet moments (exactly 0 on balanced dofs)
    /// and the method.
    /// `m`, `d` are row-scaled (see `solve_dense`); `row_s` the scales, for
    /// judging unmet moments in N·m. Unmet moments are returned scaled.
    fn solve_activities(
        &mut self,
        m: &[f64],
        d: &[f64],
        k: usize,
        n: usize,
        row_s: &[f64],
        run: &mut FrameRun,
    ) -> Result<(Vec<f64>, Vec<f64>, SolveMethod), RecruitmentError> {
        let s = self.settings.clone();
        if d.iter().all(|&x| x == 0.0) {
            self.warm = None;
            return Ok((vec![0.0; n], vec![0.0; k], SolveMethod::Trivial));
        }
        if n == 0 {
            return Ok((Vec::new(), d.to_vec(), SolveMethod::Trivial));
        }
        let tol = 1e-11 * d.iter().fold(1.0f64, |acc, x| acc.max(x.abs()));

        if obviously_infeasible(m, d, k, n, s.max_activity) {
            self.warm = None;
        } else {
            // Warm start from the previous frame.
            if s.warm_start
                && s.refine
                && let Some(w) = self.warm.take().filter(|w| w.k == k && w.n == n)
                && let Some(refined) =
                    self.refine(m, d, k, n, w.start(m, d, k, n, self.power()), tol, run)
            {
                let lambda = self.warm.as_ref().map(|w| w.lambda.clone());
                let (a, method) = self.exact_minmax(
                    m,
                    d,
                    k,
                    n,
                    refined,
                    lambda,
                    SolveMethod::WarmStart,
                    tol,
                    run,
                )?;
                return Ok((a, vec![0.0; k], method));
            }
            self.warm = None;

            // Clarabel on the primary problem.
            let f = formulate(self.kind, m, d, k, n, &s, None);
            let sol = run_clarabel(&f, &s)?;
            run.iterations += sol.iterations;
            run.statuses.push(format!("{:?}", sol.status));
            if matches!(
                sol.status,
                SolverStatus::Solved | SolverStatus::AlmostSolved
            ) {
                let mut a = clamp_activities(&sol.x[..n], s.max_activity);
                if s.refine {
                    // Clarabel: P x + q + Aᵀ z = 0, so λ = −z on the
                    // equilibrium rows matches our Lagrangians (for the
                    // polynomial one with s = ‖a‖_p, clarabel's objective).
                    let lambda: Vec<f64> = sol.z[..k].iter().map(|z| -z).collect();
                    let scale = match self.kind {
                        Kind::Power(p) => p_norm(&a, p),
                        Kind::Quadratic => p_norm(&a, 2.0),
                        Kind::MinMax | Kind::Linear => 1.0,
                    };
                    let start = Warm {
                        k,
                        n,
                        a: a.clone(),
                        lambda,
                        scale,
                    };
                    if let Some(refined) = self.refine(m, d, k, n, start, tol, run) {
                        let lambda = self.warm.as_ref().map(|w| w.lambda.clone());
                        let (a, method) = self.exact_minmax(
                            m,
                            d,
                            k,
                            n,
                            refined,
                            lambda,
                            SolveMethod::ClarabelRefined,
                            tol,
                            run,
                        )?;
                        return Ok((a, vec![0.0; k], method));
                    }
                }
                if s.polish {
                    polish(m, d, &vec![false; k], k, n, &mut a);
                }
                let lambda: Vec<f64> = sol.z[..k].iter().map(|z| -z).collect();
                let (a, method) = self.exact_minmax(
                    m,
                    d,
                    k,
                    n,
                    a,
                    Some(lambda),
                    SolveMethod::Clarabel,
                    tol,
                    run,
                )?;
                return Ok((a, vec![0.0; k], method));
            }
        }

        // Elastic problem: C f + r = d with r = S (ρ⁺ − ρ⁻), weight on Σ ρ±.
        let scale = dof_scales(m, k, n);
        let f = formulate(self.kind, m, d, k, n, &s, Some(&scale));
        let sol = run_clarabel(&f, &s)?;
        run.iterations += sol.iterations;
        run.statuses.push(format!("{:?}", sol.status));
        if !matches!(
            sol.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            return Ok((vec![0.0; n], d.to_vec(), SolveMethod::Failed));
        }
        let rho = f.rho_start.unwrap_or(n);
        let flagged: Vec<bool> = (0..k)
            .map(|j| {
                (row_s[j] * scale[j] * (sol.x[rho + j] - sol.x[rho + k + j])).abs()
                    > s.unmet_moment_tol_nm
            })
            .collect();
        let mut a = clamp_activities(&sol.x[..n], s.max_activity);
        if s.polish {
            // Balanced dofs: C f = d exactly; flagged dofs keep what they get.
            polish(m, d, &flagged, k, n, &mut a);
        }
        // Unmet moment = what the returned forces leave over, on flagged dofs.
        let r: Vec<f64> = (0..k)
            .map(|j| {
                if flagged[j] {
                    d[j] - row_dot(m, j, n, &a)
                } else {
                    0.0
                }
            })
            .collect();
        Ok((a, r, SolveMethod::Elastic))
    }

    /// Min/max only: make `β` the exact LP optimum. The tie-break
    /// `ε/2 Σ a²` moves `β` off the LP optimum whenever `ε` exceeds a
    /// problem-dependent threshold (it grows with `β` and the number of
    /// muscles, so no fixed `ε` is safe); below it the tie-broken solution is
    /// exactly the least-norm point of the LP's optimal face (Mangasarian &
    /// Meyer 1979, SIAM J Control Optim 17:745). So: certify the answer by
    /// an LP-dual lower bound; while the gap exceeds [`MINMAX_CERT_REL`] of
    /// `β`, lower `ε` by [`MINMAX_EPS_FACTOR`] (Newton from the projected
    /// dual); failing that, solve the plain LP. Other criteria pass through.
    #[allow(clippy::too_many_arguments)]
    fn exact_minmax(
        &mut self,
        m: &[f64],
        d: &[f64],
        k: usize,
        n: usize,
        a: Vec<f64>,
        lambda: Option<Vec<f64>>,
        method: SolveMethod,
        tol: f64,
        run: &mut FrameRun,
    ) -> Result<(Vec<f64>, SolveMethod), RecruitmentError> {
        let eps0 = self.settings.minmax_tie_break_weight;
        // With refinement off, clarabel's answer is returned as it is.
        if self.kind != Kind::MinMax || eps0 == 0.0 || !self.settings.refine {
            return Ok((a, method));
        }
        let amax = self.settings.max_activity;
        let (mut a, mut lam, mut eps) = (a, lambda.unwrap_or_else(|| vec![0.0; k]), eps0);
        let mut best: Option<(Vec<f64>, f64, f64)> = None; // (a, lower bound, ε)
        for step in 0..=MINMAX_EPS_STEPS {
            let beta = a.iter().copied().fold(0.0, f64::max);
            let (lb, lam_star) = minmax_certificate(m, d, k, n, &a, &lam);
            if beta <= 0.0 || beta - lb <= MINMAX_CERT_REL * beta {
                run.lower_bound = Some(lb.min(beta));
                run.eps_used = Some(eps);
                return Ok((a, method));
            }
            if best
                .as_ref()
                .is_none_or(|b| beta < b.0.iter().copied().fold(0.0, f64::max))
            {
                best = Some((a.clone(), lb, eps));
            }
            if step == MINMAX_EPS_STEPS {
                break;
            }
            // Start from the projected LP dual plus the scaled-down
            // tie-break part of the last multipliers (λ_ε ≈ λ* + ε Δ).
            let eps_new = eps * MINMAX_EPS_FACTOR;
            let r = eps_new / eps;
            let start: Vec<f64> = lam_star
                .iter()
                .zip(&lam)
                .map(|(ls, l)| ls + r * (l - ls))
                .collect();
            let model = MinMaxDual { eps: eps_new, amax };
            let res = minmax_newton(&model, m, d, k, n, start, tol);
            run.newton_iterations += res.iterations;
            match res.solution {
                Some((a2, l2)) => {
                    a = a2;
                    lam = l2;
                    eps = eps_new;
                }
                None => break,
            }
        }
        // The plain LP.
        let mut s0 = self.settings.clone();
        s0.minmax_tie_break_weight = 0.0;
        // β of an interior-point LP is good to about its tolerance.
        s0.tolerance = (s0.tolerance * 1e-2).max(1e-12);
        let f = formulate(Kind::MinMax, m, d, k, n, &s0, None);
        let sol = run_clarabel(&f, &s0)?;
        run.iterations += sol.iterations;
        run.statuses.push(format!("LP {:?}", sol.status));
        let (a_best, lb_best, eps_best) = best.expect("set on the first pass");
        let beta_best = a_best.iter().copied().fold(0.0, f64::max);
        if matches!(
            sol.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            let mut a_lp = clamp_activities(&sol.x[..n], amax);
            polish(m, d, &vec![false; k], k, n, &mut a_lp);
            let beta_lp = a_lp.iter().copied().fold(0.0, f64::max);
            let lam_lp: Vec<f64> = sol.z[..k].iter().map(|z| -z).collect();
            let (lb_lp, _) = minmax_certificate(m, d, k, n, &a_lp, &lam_lp);
            if beta_lp < beta_best {
                run.lower_bound = Some(lb_lp.max(lb_best).min(beta_lp));
                run.eps_used = Some(0.0);
                return Ok((a_lp, SolveMethod::ClarabelLp));
            }
            run.lower_bound = Some(lb_lp.max(lb_best).min(beta_best));
        } else {
            run.lower_bound = Some(lb_best.min(beta_best));
        }
        run.eps_used = Some(eps_best);
        Ok((a_best, method))
    }

    /// The polynomial power when the criterion has one, else `None`.
    fn power(&self) -> Option<f64> {
        match self.settings.criterion {
            Criterion::MinMax => None,
            Criterion::Polynomial => Some(self.settings.polynomial_power),
        }
    }

    /// Newton refinement from a starting point; on success remembers the
    /// multipliers for the next frame and returns the activities.
    #[allow(clippy::too_many_arguments)]
    fn refine(
        &mut self,
        m: &[f64],
        d: &[f64],
        k: usize,
        n: usize,
        start: Warm,
        tol: f64,
        run: &mut FrameRun,
    ) -> Option<Vec<f64>> {
        let s = &self.settings;
        let res = match self.kind {
            Kind::MinMax if s.minmax_tie_break_weight > 0.0 => {
                let model = MinMaxDual {
                    eps: s.minmax_tie_break_weight,
                    amax: s.max_activity,
                };
                minmax_newton(&model, m, d, k, n, start.lambda, tol)
            }
            Kind::Power(_) | Kind::Quadratic if start.scale > 0.0 && start.scale.is_finite() => {
                let model = PolyKkt {
                    p: s.polynomial_power,
                    scale: start.scale,
                    amax: s.max_activity,
                };
                poly_newton(&model, m, d, k, n, &start.a, start.lambda, tol)
            }
            _ => return None,
        };
        run.newton_iterations += res.iterations;
        let (a, mut lambda) = res.solution?;
        let scale = match self.kind {
            Kind::MinMax => positive_sum(m, k, n, &lambda),
            _ => {
                // Re-centre s on this frame's ‖a‖_p; g = (a/s)^{p−1} scales
                // by (s_old/s_new)^{p−1}.
                let p = s.polynomial_power;
                let s_new = p_norm(&a, p);
                let f = (start.scale / s_new).powf(p - 1.0);
                if s_new > 0.0 && f.is_finite() && f > 0.0 {
                    lambda.iter_mut().for_each(|l| *l *= f);
                    s_new
                } else {
                    start.scale
                }
            }
        };
        self.warm = Some(Warm {
            k,
            n,
            a: a.clone(),
            lambda,
            scale,
        });
        Some(a)
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        m: &[f64],
        d: &[f64],
        strengths: &[f64],
        a: Vec<f64>,
        unmet: Vec<f64>,
        method: SolveMethod,
        run: FrameRun,
    ) -> RecruitmentOutcome {
        let k = d.len();
        let n = strengths.len();
        let forces: Vec<f64> = a.iter().zip(strengths).map(|(ai, ni)| ai * ni).collect();
        let max_activity = a.iter().copied().fold(0.0, f64::max);
        let residual = (0..k)
            .map(|j| (row_dot(m, j, n, &a) + unmet[j] - d[j]).abs())
            .fold(0.0, f64::max);
        let (polynomial_power, objective) = match self.settings.criterion {
            Criterion::MinMax => (None, max_activity),
            Criterion::Polynomial => {
                let p = self.settings.polynomial_power;
                (Some(p), a.iter().map(|x| x.powf(p)).sum())
            }
        };
        let (worst_dof, worst) = unmet
            .iter()
            .enumerate()
            .fold(
                (0, 0.0),
                |(bj, bv), (j, &v)| {
                    if v.abs() > bv { (j, v.abs()) } else { (bj, bv) }
                },
            );
        let solver_status = if run.statuses.is_empty() {
            "NotRun".to_string()
        } else {
            run.statuses.join(", ")
        };
        let status = if method == SolveMethod::Failed {
            RecruitmentStatus::SolverFailed {
                solver_status: solver_status.clone(),
            }
        } else if worst > 0.0 {
            RecruitmentStatus::Infeasible {
                max_unmet_moment_nm: worst,
                worst_dof,
            }
        } else {
            RecruitmentStatus::Feasible
        };
        RecruitmentOutcome {
            status,
            method,
            criterion: self.settings.criterion,
            polynomial_power,
            forces_n: forces,
            activities: a,
            max_activity,
            objective,
            unmet_moment_nm: unmet,
            residual_nm: residual,
            iterations: run.iterations,
            newton_iterations: run.newton_iterations,
            solve_time_s: 0.0,
            solver_status,
            minmax_lower_bound: run.lower_bound,
            minmax_tie_break_used: run.eps_used,
        }
    }
}

/// Per-frame bookkeeping.
#[derive(Debug, Default)]
pub(super) struct FrameRun {
    pub(super) iterations: u32,
    pub(super) newton_iterations: u32,
    pub(super) statuses: Vec<String>,
    pub(super) lower_bound: Option<f64>,
    pub(super) eps_used: Option<f64>,
}
