//! Newton refinements of clarabel's (or the last frame's) point: semismooth
//! Newton on the min/max dual and primal–dual Newton on the polynomial KKT
//! system, plus the min/max LP-dual certificate.

use super::dense::{row_dot, solve_psd};

/// Outcome of a Newton refinement.
pub(super) struct NewtonResult {
    /// Activities and multipliers, if converged.
    pub(super) solution: Option<(Vec<f64>, Vec<f64>)>,
    pub(super) iterations: u32,
}

impl NewtonResult {
    fn fail(iterations: u32) -> Self {
        Self {
            solution: None,
            iterations,
        }
    }
}

/// The min/max answer counts as the exact LP optimum when its `β` is within
/// this fraction of a certified lower bound (the acceptance is 1e-6).
pub const MINMAX_CERT_REL: f64 = 1e-9;
/// Factor by which the tie-break weight is lowered per retry.
pub(super) const MINMAX_EPS_FACTOR: f64 = 1e-2;
/// Retries with a lower `ε` before the plain LP is solved.
pub(super) const MINMAX_EPS_STEPS: usize = 3;

/// A lower bound on the min/max LP optimum `β* = min β s.t. M a = d,
/// 0 ≤ a ≤ β` by weak duality: for any `λ`, with `g = Mᵀλ`,
/// `λᵀd = Σ g_i a_i ≤ β Σ max(0, g_i)`, so `λᵀd / Σ max(0, g_i) ≤ β*`.
/// The candidate `λ` is the tie-broken multiplier projected (least change)
/// onto the LP's complementary-slackness conditions at `a`: `g_i = 0` for
/// muscles strictly between the bounds and `Σ g_i = 1` over those at `β`.
/// If `a` is LP-optimal and the projected `λ` keeps the signs
/// (`g ≥ 0` at `β`, `g ≤ 0` at 0), the bound equals `β` to round-off.
/// Returns the best bound over {raw, projected} and the projected `λ`.
pub(super) fn minmax_certificate(
    m: &[f64],
    d: &[f64],
    k: usize,
    n: usize,
    a: &[f64],
    lambda0: &[f64],
) -> (f64, Vec<f64>) {
    let beta = a.iter().copied().fold(0.0, f64::max);
    let bound = |lam: &[f64]| -> f64 {
        let pos = positive_sum(m, k, n, lam);
        let ld: f64 = lam.iter().zip(d).map(|(l, d)| l * d).sum();
        if pos > 0.0 && ld.is_finite() {
            ld / pos
        } else {
            f64::NEG_INFINITY
        }
    };
    if beta <= 0.0 || lambda0.len() != k {
        return (bound(lambda0), lambda0.to_vec());
    }
    // Rows of the affine conditions A λ = b (each a k-vector).
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs: Vec<f64> = Vec::new();
    let mut crit = vec![0.0; k];
    for i in 0..n {
        let col: Vec<f64> = (0..k).map(|j| m[j * n + i]).collect();
        if a[i] >= beta * (1.0 - 1e-12) {
            crit.iter_mut().zip(&col).for_each(|(c, x)| *c += x);
        } else if a[i] > beta * 1e-14 {
            rows.push(col);
            rhs.push(0.0);
        }
    }
    rows.push(crit);
    rhs.push(1.0);
    let r = rows.len();
    let mut lam = lambda0.to_vec();
    // Two rounds of least-change correction (the second mops up round-off).
    for _ in 0..2 {
        let res: Vec<f64> = rows
            .iter()
            .zip(&rhs)
            .map(|(row, b)| b - row.iter().zip(&lam).map(|(x, l)| x * l).sum::<f64>())
            .collect();
        let mut g = vec![0.0; r * r];
        for p in 0..r {
            for q in p..r {
                let v: f64 = rows[p].iter().zip(&rows[q]).map(|(x, y)| x * y).sum();
                g[p * r + q] = v;
                g[q * r + p] = v;
            }
        }
        let y = solve_psd(&g, &res, r);
        for (p, row) in rows.iter().enumerate() {
            for j in 0..k {
                lam[j] += row[j] * y[p];
            }
        }
    }
    let (b0, b1) = (bound(lambda0), bound(&lam));
    (b0.max(b1), lam)
}

/// Dual of the min/max problem with tie-break: the Lagrangian
/// `β + ε/2 Σ a_i² − λᵀ(M a − d)` over `0 ≤ a_i ≤ β` (`β ≤ a_max`) is
/// minimised in closed form: with `g = Mᵀλ`, `β` solves
/// `Σ max(0, g_i − εβ) = 1` (water filling) and `a_i = clamp(g_i/ε, 0, β)`.
/// Any `λ` with `M a(λ) = d` satisfies every KKT condition, so `a(λ)` is
/// then the exact optimum.
#[derive(Debug, Clone, Copy)]
pub(super) struct MinMaxDual {
    pub(super) eps: f64,
    pub(super) amax: Option<f64>,
}

/// `a(λ)`, the dual function `h(λ)` (concave, maximised) and the Jacobian
/// `∂(M a)/∂λ = M diag(w) Mᵀ + c v vᵀ`.
pub(super) struct DualPoint {
    pub(super) a: Vec<f64>,
    pub(super) h: f64,
    pub(super) w: Vec<f64>,
    pub(super) rank1: Option<(Vec<f64>, f64)>,
}

pub(super) fn transpose_mul(m: &[f64], k: usize, n: usize, lambda: &[f64]) -> Vec<f64> {
    (0..n)
        .map(|i| (0..k).map(|j| m[j * n + i] * lambda[j]).sum())
        .collect()
}

/// `Σ_i max(0, (Mᵀλ)_i)`.
pub(super) fn positive_sum(m: &[f64], k: usize, n: usize, lambda: &[f64]) -> f64 {
    transpose_mul(m, k, n, lambda)
        .iter()
        .map(|g| g.max(0.0))
        .sum()
}

pub(super) fn minmax_point(
    model: &MinMaxDual,
    m: &[f64],
    d: &[f64],
    k: usize,
    n: usize,
    lambda: &[f64],
) -> DualPoint {
    let eps = model.eps;
    let g = transpose_mul(m, k, n, lambda);
    let mut pos: Vec<f64> = g.iter().copied().filter(|x| *x > 0.0).collect();
    pos.sort_by(|x, y| y.total_cmp(x));
    let mut beta = 0.0;
    if pos.iter().sum::<f64>() > 1.0 {
        let mut cum = 0.0;
        for (idx, gi) in pos.iter().enumerate() {
            cum += gi;
            let cand = (cum - 1.0) / (eps * (idx + 1) as f64);
            let next = pos.get(idx + 1).copied().unwrap_or(0.0) / eps;
            if cand >= next {
                beta = cand;
                break;
            }
        }
    }
    let capped = matches!(model.amax, Some(am) if beta > am);
    if let Some(am) = model.amax {
        beta = beta.min(am);
    }
    let mut a = vec![0.0; n];
    let mut w = vec![0.0; n];
    let mut h: f64 = beta + lambda.iter().zip(d).map(|(l, d)| l * d).sum::<f64>();
    let mut v = vec![0.0; k];
    let mut count = 0usize;
    for i in 0..n {
        let free = g[i] / eps;
        if free <= 0.0 {
            continue;
        }
        if free < beta {
            a[i] = free;
            w[i] = 1.0 / eps;
        } else {
            a[i] = beta;
            if !capped && beta > 0.0 {
                for (j, vj) in v.iter_mut().enumerate() {
                    *vj += m[j * n + i];
                }
                count += 1;
            }
        }
        h += 0.5 * eps * a[i] * a[i] - g[i] * a[i];
    }
    let rank1 = (count > 0).then(|| (v, 1.0 / (eps * count as f64)));
    DualPoint { a, h, w, rank1 }
}

/// (Semismooth) Newton on the concave min/max dual, whose gradient is
/// `d − M a(λ)`, with backtracking. Converged when `max |M a − d| ≤ tol`.
pub(super) fn minmax_newton(
    model: &MinMaxDual,
    m: &[f64],
    d: &[f64],
    k: usize,
    n: usize,
    mut lambda: Vec<f64>,
    tol: f64,
) -> NewtonResult {
    const MAX_ITER: u32 = 30;
    if lambda.len() != k || !lambda.iter().all(|l| l.is_finite()) {
        return NewtonResult::fail(0);
    }
    let resid = |a: &[f64]| -> Vec<f64> { (0..k).map(|j| row_dot(m, j, n, a) - d[j]).collect() };
    let norm2 = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let mut pt = minmax_point(model, m, d, k, n, &lambda);
    let mut f = resid(&pt.a);
    for it in 0..MAX_ITER {
        if f.iter().all(|x| x.abs() <= tol) {
            return NewtonResult {
                solution: Some((pt.a, lambda)),
                iterations: it,
            };
        }
        let mut jm = vec![0.0; k * k];
        for p in 0..k {
            for q in p..k {
                let mut v: f64 = (0..n).map(|i| m[p * n + i] * pt.w[i] * m[q * n + i]).sum();
                if let Some((vec, c)) = &pt.rank1 {
                    v += c * vec[p] * vec[q];
                }
                jm[p * k + q] = v;
                jm[q * k + p] = v;
            }
        }
        // A dof whose muscles are all inactive leaves J singular (the dual
        // is flat there); a tiny Levenberg shift still gives a step along
        // the gradient, which the line search then sizes.
        let maxdiag = (0..k).map(|j| jm[j * k + j]).fold(0.0, f64::max);
        if maxdiag <= 0.0 {
            return NewtonResult::fail(it + 1);
        }
        for j in 0..k {
            jm[j * k + j] += 1e-9 * maxdiag;
        }
        let grad: Vec<f64> = f.iter().map(|x| -x).collect();
        let delta = solve_psd(&jm, &grad, k);
        let slope: f64 = grad.iter().zip(&delta).map(|(g, s)| g * s).sum();
        if !(slope > 0.0 && slope.is_finite()) {
            return NewtonResult::fail(it + 1);
        }
        let f2 = norm2(&f);
        let mut t = 1.0;
        loop {
            let cand: Vec<f64> = lambda.iter().zip(&delta).map(|(l, s)| l + t * s).collect();
            let pc = minmax_point(model, m, d, k, n, &cand);
            let fc = resid(&pc.a);
            let ascent = pc.h >= pt.h + 1e-4 * t * slope;
            if pc.h.is_finite() && (ascent || norm2(&fc) <= (1.0 - 1e-4 * t) * f2) {
                lambda = cand;
                pt = pc;
                f = fc;
                break;
            }
            t *= 0.5;
            if t < 1e-12 {
                return NewtonResult::fail(it + 1);
            }
        }
    }
    NewtonResult::fail(MAX_ITER)
}

/// The polynomial criterion scaled as `Φ(a) = (s/p) Σ (a_i/s)^p` (same
/// minimiser for any `s > 0`; `s = ‖a‖_p` keeps the gradient
/// `Φ'(a_i) = (a_i/s)^{p−1}` of order one and matches clarabel's
/// multipliers).
#[derive(Debug, Clone, Copy)]
pub(super) struct PolyKkt {
    pub(super) p: f64,
    pub(super) scale: f64,
    pub(super) amax: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Bound {
    Zero,
    Free,
    Upper,
}

/// Infeasible-start primal–dual Newton on the KKT system of the polynomial
/// problem with an active set: free muscles satisfy `Φ'(a_i) = (Mᵀλ)_i`,
/// the others sit at 0 (or at `a_max`), and `M a = d`. Backtracking on the
/// (scaled) residual norm; steps keep free activities inside their bounds,
/// and a muscle whose step hits a bound joins that bound's set. After
/// convergence any bound muscle whose multiplier has the wrong sign
/// re-enters the free set. Converged when `max |M a − d| ≤ tol` and the
/// stationarity error is below 1e-12 of the largest gradient.
#[allow(clippy::too_many_arguments)]
pub(super) fn poly_newton(
    model: &PolyKkt,
    m: &[f64],
    d: &[f64],
    k: usize,
    n: usize,
    a0: &[f64],
    mut lambda: Vec<f64>,
    tol: f64,
) -> NewtonResult {
    const MAX_ITER: u32 = 60;
    let (p, s) = (model.p, model.scale);
    if lambda.len() != k || a0.len() != n || !lambda.iter().chain(a0).all(|v| v.is_finite()) {
        return NewtonResult::fail(0);
    }
    let grad = |a: f64| (a / s).powf(p - 1.0);
    let amax0 = a0.iter().copied().fold(0.0, f64::max);
    if amax0 <= 0.0 {
        return NewtonResult::fail(0);
    }
    let upper = model.amax.unwrap_or(f64::INFINITY);
    let g0 = transpose_mul(m, k, n, &lambda);
    let mut a = a0.to_vec();
    let mut set: Vec<Bound> = (0..n)
        .map(|i| {
            if a0[i] >= upper * (1.0 - 1e-9) {
                Bound::Upper
            } else if a0[i] > 1e-6 * amax0 && g0[i] > 0.0 {
                Bound::Free
            } else {
                Bound::Zero
            }
        })
        .collect();
    for i in 0..n {
        match set[i] {
            Bound::Zero => a[i] = 0.0,
            Bound::Upper => a[i] = upper,
            Bound::Free => {}
        }
    }
    // Residual weights: stationarity relative to the initial largest
    // gradient, equilibrium relative to the moments.
    let w_stat = 1.0 / a.iter().map(|&x| grad(x)).fold(1e-300, f64::max);
    let w_eq = 1.0 / d.iter().fold(1.0f64, |acc, x| acc.max(x.abs()));
    // Residuals: stationarity r (free muscles), equilibrium c; merit ‖W(r, c)‖.
    let residuals = |a: &[f64], lambda: &[f64], set: &[Bound]| {
        let g = transpose_mul(m, k, n, lambda);
        let r: Vec<f64> = (0..n)
            .map(|i| {
                if set[i] == Bound::Free {
                    grad(a[i]) - g[i]
                } else {
                    0.0
                }
            })
            .collect();
        let c: Vec<f64> = (0..k).map(|j| row_dot(m, j, n, a) - d[j]).collect();
        let merit = (r.iter().map(|x| (x * w_stat).powi(2)).sum::<f64>()
            + c.iter().map(|x| (x * w_eq).powi(2)).sum::<f64>())
        .sqrt();
        (g, r, c, merit)
    };
    let mut hinv = vec![0.0; n];
    let mut reentries = vec![0u8; n];
    for it in 0..MAX_ITER {
        let (g, r, c, merit) = residuals(&a, &lambda, &set);
        let gmax = (0..n)
            .filter(|&i| set[i] != Bound::Zero)
            .map(|i| grad(a[i]))
            .fold(0.0, f64::max);
        let stat = r.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
        if c.iter().all(|x| x.abs() <= tol) && stat <= 1e-12 * gmax {
            // KKT signs of the bound muscles; let offenders back in. The
            // threshold 1e-9 of the largest gradient bounds the objective's
            // suboptimality at ~1e-9 relative (for large p, activities below
            // ~s·1e-9^{1/(p−1)} cost nothing measurable and are not
            // resolvable in double precision). Each muscle may re-enter
            // twice, to stop cycling.
            let mut changed = false;
            for i in 0..n {
                let offends = match set[i] {
                    Bound::Zero => g[i] > 1e-9 * gmax,
                    Bound::Upper => g[i] < grad(upper) - 1e-9 * gmax,
                    Bound::Free => false,
                };
                if !offends {
                    continue;
                }
                if reentries[i] >= 2 {
                    return NewtonResult::fail(it + 1);
                }
                reentries[i] += 1;
                a[i] = match set[i] {
                    Bound::Zero => (s * g[i].powf(1.0 / (p - 1.0))).min(0.5 * upper),
                    _ => upper * (1.0 - 1e-6),
                };
                set[i] = Bound::Free;
                changed = true;
            }
            if !changed {
                return NewtonResult {
                    solution: Some((a, lambda)),
                    iterations: it,
                };
            }
            continue;
        }
        // H_i⁻¹ = s (a_i/s)^{2−p} / (p − 1) for free muscles.
        for i in 0..n {
            hinv[i] = if set[i] == Bound::Free {
                s * (a[i] / s).powf(2.0 - p) / (p - 1.0)
            } else {
                0.0
            };
        }
        if !hinv.iter().all(|h| h.is_finite()) {
            return NewtonResult::fail(it + 1);
        }
        // (M H⁻¹ Mᵀ) δλ = −c + M H⁻¹ r ; δa = H⁻¹ (Mᵀ δλ − r).
        let mut jm = vec![0.0; k * k];
        let mut rhs = vec![0.0; k];
        for pj in 0..k {
            rhs[pj] = -c[pj] + (0..n).map(|i| m[pj * n + i] * hinv[i] * r[i]).sum::<f64>();
            for qj in pj..k {
                let v: f64 = (0..n)
                    .map(|i| m[pj * n + i] * hinv[i] * m[qj * n + i])
                    .sum();
                jm[pj * k + qj] = v;
                jm[qj * k + pj] = v;
            }
        }
        let dl = solve_psd(&jm, &rhs, k);
        let mtdl = transpose_mul(m, k, n, &dl);
        let da: Vec<f64> = (0..n).map(|i| hinv[i] * (mtdl[i] - r[i])).collect();
        // Largest step keeping free activities inside [0, a_max].
        let mut t_block = 1.0f64;
        let mut blocking = None;
        for i in 0..n {
            if set[i] != Bound::Free {
                continue;
            }
            let lim = if da[i] < 0.0 {
                a[i] / -da[i]
            } else if da[i] > 0.0 && upper.is_finite() {
                (upper - a[i]) / da[i]
            } else {
                f64::INFINITY
            };
            if lim < t_block {
                t_block = lim;
                blocking = Some(i);
            }
        }
        if !(t_block.is_finite() && dl.iter().chain(&da).all(|x| x.is_finite())) {
            return NewtonResult::fail(it + 1);
        }
        // Backtracking on the merit from the largest feasible step.
        let mut t = t_block;
        let mut trial_set = set.clone();
        let (cand_a, cand_l) = loop {
            let mut ca = a.clone();
            for i in 0..n {
                if set[i] == Bound::Free {
                    ca[i] = (a[i] + t * da[i]).max(0.0);
                }
            }
            trial_set.copy_from_slice(&set);
            if t == t_block
                && let Some(i) = blocking
            {
                if da[i] < 0.0 {
                    trial_set[i] = Bound::Zero;
                    ca[i] = 0.0;
                } else {
                    trial_set[i] = Bound::Upper;
                    ca[i] = upper;
                }
            }
            let cl: Vec<f64> = lambda.iter().zip(&dl).map(|(l, x)| l + t * x).collect();
            let (_, _, _, cm) = residuals(&ca, &cl, &set);
            // A step onto a bound always counts as progress (the set shrinks).
            if cm <= (1.0 - 0.01 * t) * merit || (t == t_block && blocking.is_some()) {
                break (ca, cl);
            }
            t *= 0.5;
            if t < 1e-10 {
                return NewtonResult::fail(it + 1);
            }
        };
        a = cand_a;
        lambda = cand_l;
        set.copy_from_slice(&trial_set);
    }
    NewtonResult::fail(MAX_ITER)
}

/// `‖a‖_p`, computed without overflow.
pub(super) fn p_norm(a: &[f64], p: f64) -> f64 {
    let mx = a.iter().copied().fold(0.0, f64::max);
    if mx == 0.0 {
        return 0.0;
    }
    mx * a
        .iter()
        .map(|x| (x / mx).powf(p))
        .sum::<f64>()
        .powf(1.0 / p)
}
