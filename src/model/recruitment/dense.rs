//! Dense helpers on the row-major `M` (`n_dof × n_muscles`): capacities,
//! infeasibility tests, the balance polish and the semidefinite solve.

use nalgebra::{DMatrix, DVector};

/// Per-dof moment capacity `S_j = Σ_i |M_ji|` (N·m), floored at 1 N·m.
pub(super) fn dof_scales(m: &[f64], k: usize, n: usize) -> Vec<f64> {
    (0..k)
        .map(|j| {
            m[j * n..(j + 1) * n]
                .iter()
                .map(|x| x.abs())
                .sum::<f64>()
                .max(1.0)
        })
        .collect()
}

/// Cheap sufficient tests for infeasibility, dof by dof: the needed moment
/// has a sign no muscle can produce, or exceeds the capacity at the
/// activity bound.
pub(super) fn obviously_infeasible(
    m: &[f64],
    d: &[f64],
    k: usize,
    n: usize,
    amax: Option<f64>,
) -> bool {
    (0..k).any(|j| {
        let row = &m[j * n..(j + 1) * n];
        let pos: f64 = row.iter().filter(|x| **x > 0.0).sum();
        let neg: f64 = row.iter().filter(|x| **x < 0.0).sum();
        let dj = d[j];
        if dj > 0.0 && pos == 0.0 || dj < 0.0 && neg == 0.0 {
            return true;
        }
        match amax {
            Some(am) => dj > am * pos * (1.0 + 1e-9) || dj < am * neg * (1.0 + 1e-9),
            None => false,
        }
    })
}

/// Interior-point activities clipped into `[0, a_max]`.
pub(super) fn clamp_activities(x: &[f64], amax: Option<f64>) -> Vec<f64> {
    let hi = amax.unwrap_or(f64::INFINITY);
    x.iter().map(|v| v.clamp(0.0, hi)).collect()
}

pub(super) fn row_dot(m: &[f64], j: usize, n: usize, a: &[f64]) -> f64 {
    m[j * n..(j + 1) * n]
        .iter()
        .zip(a)
        .map(|(x, y)| x * y)
        .sum()
}

/// Weighted least-norm correction: repeatedly find the smallest change
/// `δ = W Mᵀ λ`, `W = diag(a_i + floor)`, with `M δ = target − M a` on the
/// balanced dofs, and apply `a ← max(0, a + δ)`. The weights make each
/// change proportional to the activity, so inactive muscles stay (nearly)
/// inactive and bounds move by ~tolerance only. Kept only if it lowers the
/// residual.
pub(super) fn polish(m: &[f64], target: &[f64], unmet: &[bool], k: usize, n: usize, a: &mut [f64]) {
    let rows: Vec<usize> = (0..k).filter(|&j| !unmet[j]).collect();
    if rows.is_empty() || n == 0 {
        return;
    }
    let resid = |a: &[f64]| -> Vec<f64> {
        rows.iter()
            .map(|&j| target[j] - row_dot(m, j, n, a))
            .collect()
    };
    let maxabs = |v: &[f64]| v.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
    let mut best = maxabs(&resid(a));
    let amax = a.iter().copied().fold(0.0, f64::max);
    let floor = 1e-9 * amax.max(1e-12);
    let kr = rows.len();
    let mut trial = a.to_vec();
    for _ in 0..3 {
        let res = resid(&trial);
        if maxabs(&res) == 0.0 {
            break;
        }
        let w: Vec<f64> = trial.iter().map(|x| x + floor).collect();
        // G = M_r W M_rᵀ (kr × kr).
        let mut g = vec![0.0; kr * kr];
        for (p, &jp) in rows.iter().enumerate() {
            for (q, &jq) in rows.iter().enumerate().skip(p) {
                let v: f64 = (0..n).map(|i| m[jp * n + i] * w[i] * m[jq * n + i]).sum();
                g[p * kr + q] = v;
                g[q * kr + p] = v;
            }
        }
        let lambda = solve_psd(&g, &res, kr);
        for i in 0..n {
            let mt_l: f64 = rows
                .iter()
                .enumerate()
                .map(|(p, &j)| m[j * n + i] * lambda[p])
                .sum();
            trial[i] = (trial[i] + w[i] * mt_l).max(0.0);
        }
        let r = maxabs(&resid(&trial));
        if r < best {
            best = r;
            a.copy_from_slice(&trial);
        } else {
            break;
        }
    }
}

/// Solve `G x = r` for symmetric positive semidefinite `G` (row-major,
/// `n × n`). Positive definite with every pivot above 1e-13 of the largest
/// diagonal: Cholesky. Otherwise (a dof with no active muscle, a redundant
/// row) the least-norm solution over the eigenvectors whose eigenvalues
/// exceed 1e-13 of the largest, so components along a null direction are
/// zero rather than amplified.
///
/// No hand kernel kept: `psd_solve_timing` (dev profile, loaded machine)
/// gave 2.5 / 4.3 / 7.6 µs for k = 4 / 8 / 12 against 0.9 / 2.4 / 7.3 µs
/// for the former hand-written LDLᵀ; a frame makes a few such solves beside
/// clarabel's milliseconds.
pub(super) fn solve_psd(g: &[f64], r: &[f64], n: usize) -> Vec<f64> {
    let gm = DMatrix::from_row_slice(n, n, g);
    let rv = DVector::from_column_slice(r);
    let maxdiag = gm.diagonal().iter().copied().fold(0.0f64, f64::max);
    if let Some(ch) = gm.clone().cholesky() {
        let l = ch.l_dirty();
        if (0..n).all(|j| l[(j, j)] * l[(j, j)] > 1e-13 * maxdiag) {
            return ch.solve(&rv).as_slice().to_vec();
        }
    }
    let e = gm.symmetric_eigen();
    let tol = 1e-13 * e.eigenvalues.iter().copied().fold(maxdiag, f64::max);
    let mut x = DVector::zeros(n);
    for (i, &l) in e.eigenvalues.iter().enumerate() {
        if l > tol {
            let v = e.eigenvectors.column(i);
            x += v * (v.dot(&rv) / l);
        }
    }
    x.as_slice().to_vec()
}
