//! The cone programs as posed to clarabel.

use super::{RecruitmentError, RecruitmentSettings};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// Internal problem family.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Kind {
    /// min β, a ≤ β.
    MinMax,
    /// p = 1: min Σ a.
    Linear,
    /// p = 2: min u, ‖a‖₂ ≤ u (second-order cone).
    Quadratic,
    /// p ∉ {1, 2}: min u, ‖a‖_p ≤ u (power cones).
    Power(f64),
}

/// Column-wise sparse builder for `A`.
pub(super) struct ColBuilder {
    pub(super) rows: usize,
    pub(super) cols: Vec<Vec<(usize, f64)>>,
}

impl ColBuilder {
    fn new(n_var: usize) -> Self {
        Self {
            rows: 0,
            cols: vec![Vec::new(); n_var],
        }
    }

    fn push(&mut self, row: usize, col: usize, val: f64) {
        if val != 0.0 {
            self.cols[col].push((row, val));
        }
    }

    fn build(mut self) -> CscMatrix<f64> {
        let mut colptr = Vec::with_capacity(self.cols.len() + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for col in &mut self.cols {
            col.sort_by_key(|e| e.0);
            for &(r, v) in col.iter() {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(self.rows, self.cols.len(), colptr, rowval, nzval)
    }
}

/// A cone program `min ½xᵀPx + qᵀx, Ax + s = b, s ∈ K`.
pub(super) struct Formulation {
    pub(super) p: CscMatrix<f64>,
    pub(super) q: Vec<f64>,
    pub(super) a: CscMatrix<f64>,
    pub(super) b: Vec<f64>,
    pub(super) cones: Vec<SupportedConeT<f64>>,
    /// First of the 2k slack variables (ρ⁺ then ρ⁻) in the elastic problem.
    pub(super) rho_start: Option<usize>,
}

/// Build the cone program. Variables: `a` (n activities) first, then
/// criterion auxiliaries, then (elastic only) `ρ⁺, ρ⁻` (k each).
pub(super) fn formulate(
    kind: Kind,
    m: &[f64],
    d: &[f64],
    k: usize,
    n: usize,
    s: &RecruitmentSettings,
    elastic_scale: Option<&[f64]>,
) -> Formulation {
    // Variable layout.
    let aux = match kind {
        Kind::MinMax | Kind::Quadratic => 1,
        Kind::Linear => 0,
        Kind::Power(_) => n + 1, // r_1..r_n, u
    };
    let rho_start = elastic_scale.map(|_| n + aux);
    let n_var = n + aux + if elastic_scale.is_some() { 2 * k } else { 0 };
    let beta = n; // β or u (when aux ≥ 1)
    let u = match kind {
        Kind::Power(_) => 2 * n,
        _ => n,
    };

    let mut q = vec![0.0; n_var];
    let mut a = ColBuilder::new(n_var);
    let mut b = Vec::new();
    let mut cones = Vec::new();
    let mut row = 0;

    // Equilibrium: M a (+ S ρ⁺ − S ρ⁻) = d.
    for j in 0..k {
        for i in 0..n {
            a.push(row + j, i, m[j * n + i]);
        }
        if let (Some(r0), Some(sc)) = (rho_start, elastic_scale) {
            a.push(row + j, r0 + j, sc[j]);
            a.push(row + j, r0 + k + j, -sc[j]);
        }
        b.push(d[j]);
    }
    row += k;
    cones.push(SupportedConeT::ZeroConeT(k));

    // Nonnegative orthant block.
    let nn_start = row;
    for i in 0..n {
        a.push(row, i, -1.0); // a_i ≥ 0
        b.push(0.0);
        row += 1;
    }
    match kind {
        Kind::MinMax => {
            for i in 0..n {
                a.push(row, i, 1.0); // a_i − β ≤ 0
                a.push(row, beta, -1.0);
                b.push(0.0);
                row += 1;
            }
            if let Some(amax) = s.max_activity {
                a.push(row, beta, 1.0); // β ≤ a_max
                b.push(amax);
                row += 1;
            }
        }
        _ => {
            if let Some(amax) = s.max_activity {
                for i in 0..n {
                    a.push(row, i, 1.0); // a_i ≤ a_max
                    b.push(amax);
                    row += 1;
                }
            }
        }
    }
    if let Kind::Power(_) = kind {
        for i in 0..n {
            a.push(row, n + i, 1.0); // Σ r_i − u ≤ 0
        }
        a.push(row, u, -1.0);
        b.push(0.0);
        row += 1;
    }
    if let Some(r0) = rho_start {
        for j in 0..2 * k {
            a.push(row, r0 + j, -1.0); // ρ ≥ 0
            b.push(0.0);
            row += 1;
        }
    }
    cones.push(SupportedConeT::NonnegativeConeT(row - nn_start));

    // Criterion cones and objective.
    match kind {
        Kind::MinMax => q[beta] = 1.0,
        Kind::Linear => q[..n].iter_mut().for_each(|x| *x = 1.0),
        Kind::Quadratic => {
            q[u] = 1.0;
            // (u, a) ∈ SOC(n + 1)
            a.push(row, u, -1.0);
            b.push(0.0);
            for i in 0..n {
                a.push(row + 1 + i, i, -1.0);
                b.push(0.0);
            }
            row += n + 1;
            cones.push(SupportedConeT::SecondOrderConeT(n + 1));
        }
        Kind::Power(p) => {
            q[u] = 1.0;
            // (r_i, u, a_i) ∈ K_pow(1/p): r_i^{1/p} u^{1−1/p} ≥ |a_i|.
            for i in 0..n {
                a.push(row, n + i, -1.0);
                a.push(row + 1, u, -1.0);
                a.push(row + 2, i, -1.0);
                b.extend_from_slice(&[0.0, 0.0, 0.0]);
                row += 3;
                cones.push(SupportedConeT::PowerConeT(1.0 / p));
            }
        }
    }
    if let Some(r0) = rho_start {
        q[r0..r0 + 2 * k]
            .iter_mut()
            .for_each(|x| *x = s.infeasibility_weight);
    }
    a.rows = row;

    // Quadratic part: only the min/max tie-break ε/2 Σ a².
    let eps = s.minmax_tie_break_weight;
    let p = if kind == Kind::MinMax && eps > 0.0 {
        let mut colptr = Vec::with_capacity(n_var + 1);
        colptr.push(0);
        for c in 0..n_var {
            colptr.push(colptr[c] + usize::from(c < n));
        }
        CscMatrix::new(n_var, n_var, colptr, (0..n).collect(), vec![eps; n])
    } else {
        CscMatrix::zeros((n_var, n_var))
    };

    Formulation {
        p,
        q,
        a: a.build(),
        b,
        cones,
        rho_start,
    }
}

pub(super) fn clarabel_settings(s: &RecruitmentSettings) -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        max_iter: s.max_iterations,
        tol_gap_abs: s.tolerance,
        tol_gap_rel: s.tolerance,
        tol_feas: s.tolerance,
        tol_infeas_abs: s.tolerance,
        tol_infeas_rel: s.tolerance,
        presolve_enable: false,
        max_threads: 1,
        ..DefaultSettings::default()
    }
}

/// What is kept of a clarabel run.
pub(super) struct ClarabelRun {
    pub(super) status: SolverStatus,
    pub(super) x: Vec<f64>,
    pub(super) z: Vec<f64>,
    pub(super) iterations: u32,
}

pub(super) fn run_clarabel(
    f: &Formulation,
    s: &RecruitmentSettings,
) -> Result<ClarabelRun, RecruitmentError> {
    let mut solver = DefaultSolver::new(&f.p, &f.q, &f.a, &f.b, &f.cones, clarabel_settings(s))
        .map_err(|e| RecruitmentError::SolverSetup(e.to_string()))?;
    solver.solve();
    let sol = &solver.solution;
    let finite = sol.x.iter().chain(&sol.z).all(|v| v.is_finite());
    Ok(ClarabelRun {
        status: if finite {
            sol.status
        } else {
            SolverStatus::NumericalError
        },
        x: sol.x.clone(),
        z: sol.z.clone(),
        iterations: sol.iterations,
    })
}
