//! Dense helpers on the row-major `M` (`n_dof × n_muscles`): capacities,
//! infeasibility tests and the balance polish.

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
        let lambda = ldl_solve_psd(&mut g, &res, kr);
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
/// overwritten) by LDLᵀ, dropping pivots below 1e-13 of the largest
/// diagonal (their components of `x` are set to zero).
pub(super) fn ldl_solve_psd(g: &mut [f64], r: &[f64], n: usize) -> Vec<f64> {
    let maxdiag = (0..n).map(|i| g[i * n + i]).fold(0.0f64, f64::max);
    let tol = 1e-13 * maxdiag;
    let mut dvec = vec![0.0; n];
    // In-place: lower triangle holds L (unit diagonal implied).
    for j in 0..n {
        let mut dj = g[j * n + j];
        for p in 0..j {
            dj -= g[j * n + p] * g[j * n + p] * dvec[p];
        }
        if dj <= tol {
            dvec[j] = 0.0;
            for i in j + 1..n {
                g[i * n + j] = 0.0;
            }
            continue;
        }
        dvec[j] = dj;
        for i in j + 1..n {
            let mut v = g[i * n + j];
            for p in 0..j {
                v -= g[i * n + p] * g[j * n + p] * dvec[p];
            }
            g[i * n + j] = v / dj;
        }
    }
    // Forward (L y = r), diagonal, backward (Lᵀ x = z).
    let mut y = r.to_vec();
    for i in 0..n {
        for p in 0..i {
            y[i] -= g[i * n + p] * y[p];
        }
    }
    for i in 0..n {
        y[i] = if dvec[i] > 0.0 { y[i] / dvec[i] } else { 0.0 };
    }
    for i in (0..n).rev() {
        for p in i + 1..n {
            y[i] -= g[p * n + i] * y[p];
        }
    }
    y
}
