//! An independent min/max solver, for checking the main path.

use super::{RecruitmentError, RecruitmentProblem};

/// A second, independent min/max solver for checking: a dense two-phase
/// simplex with Bland's rule (no clarabel, no Newton, no tie-break) on
/// `min β s.t. C diag(N) a = d, a_i + s_i − β = 0, a, s, β ≥ 0`. Slow
/// (dense tableau, O(100) pivots of a (k+n) × (2n+1+k) table) but exact up
/// to round-off. Returns `Ok(Some(β*))`, or `Ok(None)` when the frame is
/// infeasible; ignores `max_activity`.
pub fn minmax_simplex(problem: &RecruitmentProblem) -> Result<Option<f64>, RecruitmentError> {
    problem.validate()?;
    let (k, n) = (problem.n_dof(), problem.n_muscles());
    // Columns: a (n), β (1), s (n), artificials (k). Rows: k moment rows,
    // then n rows a_i + s_i − β = 0 (basic s_i, b = 0).
    let nv = 2 * n + 1 + k;
    let rows = k + n;
    let (beta_col, s0, art0) = (n, n + 1, 2 * n + 1);
    let w = nv + 1; // last column: right-hand side
    let mut t = vec![0.0; rows * w];
    for j in 0..k {
        let mut row: Vec<f64> = (0..n)
            .map(|i| problem.moment_arms_m[j][i] * problem.strengths_n[i])
            .collect();
        let mut b = problem.joint_moments_nm[j];
        // Equilibrate and make b ≥ 0.
        let scale = row.iter().fold(b.abs(), |acc, x| acc.max(x.abs()));
        let sign = if b < 0.0 { -1.0 } else { 1.0 };
        let f = if scale > 0.0 { sign / scale } else { 1.0 };
        row.iter_mut().for_each(|x| *x *= f);
        b *= f;
        t[j * w..j * w + n].copy_from_slice(&row);
        t[j * w + art0 + j] = 1.0;
        t[j * w + nv] = b;
    }
    for i in 0..n {
        let r = (k + i) * w;
        t[r + i] = 1.0;
        t[r + beta_col] = -1.0;
        t[r + s0 + i] = 1.0;
    }
    let mut basis: Vec<usize> = (0..k)
        .map(|j| art0 + j)
        .chain((0..n).map(|i| s0 + i))
        .collect();
    let original = t.clone();
    const TOL: f64 = 1e-11;

    // One simplex phase on cost vector `c` (columns allowed: `allowed`).
    let phase =
        |t: &mut Vec<f64>, basis: &mut Vec<usize>, c: &[f64], allowed: &dyn Fn(usize) -> bool| {
            for _ in 0..20_000 {
                // Reduced costs c_j − c_Bᵀ B⁻¹ A_j; Bland: first negative. The
                // tests are relative to the column's size: a weak muscle's
                // column is tiny, yet a step along it can be large.
                let colmax = |j: usize| (0..rows).fold(0.0f64, |m, r| m.max(t[r * w + j].abs()));
                let entering = (0..nv)
                    .filter(|&j| allowed(j) && !basis.contains(&j))
                    .find(|&j| {
                        let z: f64 = (0..rows).map(|r| c[basis[r]] * t[r * w + j]).sum();
                        c[j] - z < -TOL * colmax(j).max(f64::MIN_POSITIVE)
                    });
                let Some(e) = entering else { return true };
                let piv_tol = 1e-9 * colmax(e);
                let mut leave: Option<(usize, f64)> = None;
                for r in 0..rows {
                    let x = t[r * w + e];
                    if x > piv_tol {
                        let ratio = t[r * w + nv] / x;
                        match leave {
                            Some((lr, lv))
                                if ratio > lv + 1e-14
                                    || (ratio >= lv - 1e-14 && basis[r] > basis[lr]) => {}
                            _ => leave = Some((r, ratio)),
                        }
                    }
                }
                let Some((p, _)) = leave else { return false }; // unbounded
                pivot(t, w, rows, p, e);
                basis[p] = e;
            }
            false
        };

    // Phase 1: minimise the artificials.
    let c1: Vec<f64> = (0..nv).map(|j| if j >= art0 { 1.0 } else { 0.0 }).collect();
    phase(&mut t, &mut basis, &c1, &|_| true);
    let infeas: f64 = (0..rows)
        .filter(|&r| basis[r] >= art0)
        .map(|r| t[r * w + nv])
        .sum();
    if infeas > 1e-9 {
        return Ok(None);
    }
    // Drive zero-level artificials out of the basis where possible.
    for r in 0..rows {
        if basis[r] >= art0
            && let Some(e) = (0..art0).find(|&j| !basis.contains(&j) && t[r * w + j].abs() > 1e-9)
        {
            pivot(&mut t, w, rows, r, e);
            basis[r] = e;
        }
    }
    // Phase 2: minimise β, artificials barred.
    let c2: Vec<f64> = (0..nv)
        .map(|j| if j == beta_col { 1.0 } else { 0.0 })
        .collect();
    if !phase(&mut t, &mut basis, &c2, &|j| j < art0) {
        return Ok(None);
    }
    // The tableau's values carry the round-off of every pivot (noticeable
    // when strengths span orders of magnitude); solve the final basis
    // afresh from the original data (Gaussian elimination, partial
    // pivoting) for the vertex's exact β.
    let Some(r_beta) = (0..rows).position(|r| basis[r] == beta_col) else {
        return Ok(Some(0.0));
    };
    let mut a = vec![0.0; rows * (rows + 1)];
    for r in 0..rows {
        for (c, &col) in basis.iter().enumerate() {
            a[r * (rows + 1) + c] = original[r * w + col];
        }
        a[r * (rows + 1) + rows] = original[r * w + nv];
    }
    let ww = rows + 1;
    for c in 0..rows {
        let p = (c..rows)
            .max_by(|&x, &y| a[x * ww + c].abs().total_cmp(&a[y * ww + c].abs()))
            .unwrap_or(c);
        if a[p * ww + c].abs() < 1e-300 {
            // Singular (a redundant row kept its artificial): the tableau's value.
            return Ok(Some(t[r_beta * w + nv]));
        }
        for col in 0..ww {
            a.swap(c * ww + col, p * ww + col);
        }
        for r in 0..rows {
            if r != c {
                let f = a[r * ww + c] / a[c * ww + c];
                if f != 0.0 {
                    for col in c..ww {
                        a[r * ww + col] -= f * a[c * ww + col];
                    }
                }
            }
        }
    }
    Ok(Some(a[r_beta * ww + rows] / a[r_beta * ww + r_beta]))
}

// ---------------------------------------------------------------------------
// Tests

/// One Gauss–Jordan pivot of the row-major tableau `t` (`rows` × `w`) on
/// row `p`, column `e`: row `p` scaled to 1 there, the column cleared
/// elsewhere.
fn pivot(t: &mut [f64], w: usize, rows: usize, p: usize, e: usize) {
    let piv = t[p * w + e];
    for col in 0..w {
        t[p * w + col] /= piv;
    }
    for r in 0..rows {
        if r != p {
            let f = t[r * w + e];
            if f != 0.0 {
                for col in 0..w {
                    t[r * w + col] -= f * t[p * w + col];
                }
            }
        }
    }
}
