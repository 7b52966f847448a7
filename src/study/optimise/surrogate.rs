//! The surrogate loop of thesis ch. 7 (after Forrester, Sóbester & Keane
//! 2008): an optimised Latin hypercube of `initial` points, one Kriging
//! model per objective (egobox-gp: constant mean, squared-exponential
//! correlation, hyperparameters by maximum likelihood), and infill by the
//! largest expected hypervolume improvement (EHVI) until the budget.
//!
//! - EHVI of two objectives in closed form: the region the current front
//!   does not dominate (within the reference point) is a union of
//!   rectangles, and for independent Gaussian predictions the probability
//!   of dominating a point factorises, so each rectangle's share is a
//!   product of two one-dimensional integrals of the normal CDF
//!   (ψ(b) = (b−μ)Φ + σφ). Objectives are scaled to [0, 1] over the
//!   successful evaluations; the reference point is 1.1 in each.
//! - The EHVI is maximised over a random candidate set (plus points near
//!   the current front) and refined by a shrinking random local search.
//! - Batches of `batch` points per iteration by the kriging believer: after
//!   each pick, the models take their own prediction there as data (fixed
//!   hyperparameters), so the next pick goes elsewhere; a batch is
//!   evaluated in parallel.
//! - A failed evaluation is imputed as in the thesis: the models fitted to
//!   the successes predict it, and the prediction joins the data (so the
//!   search does not come back to it); it never joins the front.
//! - Hyperparameters are tuned (COBYLA, multistart) on the data every
//!   `retune_every` evaluations and held between (a tuning of 15 length
//!   scales costs ~100× a fit with them fixed). Every pick is a pure
//!   function of the settings, the seed and the evaluations before it.

use super::pareto::{non_dominated, staircase};
use super::problem::{History, Problem};
use crate::rng::Rng;
use egobox_doe::{Lhs, LhsKind, SamplingMethod};
use egobox_gp::correlation_models::SquaredExponentialCorr;
use egobox_gp::mean_models::ConstantMean;
use egobox_gp::{GaussianProcess, Kriging, ThetaTuning};
use linfa::prelude::*;
use ndarray::{Array1, Array2};
use rand_xoshiro::Xoshiro256Plus;
use rand_xoshiro::rand_core::SeedableRng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Mutex;

pub type Gp = GaussianProcess<f64, ConstantMean, SquaredExponentialCorr>;

#[derive(Debug, Clone, PartialEq)]
pub struct SurrogateSettings {
    /// Points of the optimised Latin hypercube (thesis: 75).
    pub initial: usize,
    /// Total evaluations, the hypercube included (thesis: 75 + 150).
    pub evaluations: usize,
    /// Infill points per iteration (kriging believer).
    pub batch: usize,
    /// Random candidates for the EHVI search per pick.
    pub candidates: usize,
    /// Rounds of the local refinement of the best candidates.
    pub local_rounds: usize,
    /// Evaluations between re-tunings of the Kriging hyperparameters.
    pub retune_every: usize,
    /// Extra starts of the likelihood optimisation (0 or ≥ 2: egobox seeds
    /// a single extra start from entropy, which would break determinism).
    pub likelihood_starts: usize,
}

impl Default for SurrogateSettings {
    fn default() -> Self {
        Self {
            initial: 75,
            evaluations: 225,
            batch: 2,
            candidates: 2000,
            local_rounds: 20,
            retune_every: 25,
            likelihood_starts: 2,
        }
    }
}

/// The optimised Latin hypercube of `n` points in `[0, 1]^d` (egobox-doe's
/// enhanced stochastic evolutionary maximin design, Jin et al. 2005),
/// seeded.
pub fn initial_design(n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    if n == 0 || d == 0 {
        return Vec::new();
    }
    let limits = Array2::from_shape_fn((d, 2), |(_, j)| j as f64);
    let doe = Lhs::new(&limits)
        .kind(LhsKind::Optimized)
        .with_rng(Xoshiro256Plus::seed_from_u64(seed))
        .sample(n);
    doe.outer_iter().map(|r| r.to_vec()).collect()
}

/// Standard normal density and distribution function.
fn phi(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// Φ(z) through erfc (W. J. Cody's rational Chebyshev form as in Numerical
/// Recipes' erfc, relative error < 1.2e-7: far below the EHVI's own
/// uncertainty).
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// ∫_{−∞}^{b} Φ((z − μ)/σ) dz = E[(b − Y)⁺] for Y ~ N(μ, σ²).
fn psi(b: f64, mu: f64, sigma: f64) -> f64 {
    if b == f64::NEG_INFINITY {
        return 0.0;
    }
    if sigma <= 1e-12 {
        return (b - mu).max(0.0);
    }
    let z = (b - mu) / sigma;
    (b - mu) * normal_cdf(z) + sigma * phi(z)
}

/// The expected hypervolume improvement of a point predicted N(μ_k, σ_k²)
/// (independent) over the 2-D front `stairs` (non-dominated, f1
/// ascending) within the reference point `r`, minimisation.
pub fn ehvi_2d(mu: [f64; 2], sigma: [f64; 2], stairs: &[[f64; 2]], r: [f64; 2]) -> f64 {
    // Strip i spans f1 ∈ [p_{i−1}.f1, p_i.f1] and f2 below p_{i−1}.f2,
    // with p_0 = (−∞, r2) and p_{k+1}.f1 = r1.
    let mut total = 0.0;
    let mut prev = [f64::NEG_INFINITY, r[1]];
    let mut psi1_prev = 0.0;
    for p in stairs
        .iter()
        .chain(std::iter::once(&[r[0], f64::NEG_INFINITY]))
    {
        let psi1 = psi(p[0], mu[0], sigma[0]);
        total += (psi1 - psi1_prev) * psi(prev[1], mu[1], sigma[1]);
        psi1_prev = psi1;
        prev = *p;
    }
    total.max(0.0)
}

/// Fits of the objectives' models, hyperparameters tuned or given.
fn fit(x: &Array2<f64>, y: &Array1<f64>, theta: Option<&Array1<f64>>, starts: usize) -> Option<Gp> {
    let mut p = Kriging::params();
    p = match theta {
        Some(t) => p.theta_tuning(ThetaTuning::Fixed(t.clone())),
        None => p.n_start(starts),
    };
    p.fit(&Dataset::new(x.clone(), y.clone())).ok()
}

fn to_array(rows: &[Vec<f64>]) -> Array2<f64> {
    let d = rows.first().map_or(0, |r| r.len());
    Array2::from_shape_fn((rows.len(), d), |(i, j)| rows[i][j])
}

/// A stable fingerprint of the evaluations a tuning was made on (so the
/// cache of tuned hyperparameters can never serve another history).
fn fingerprint(h: &History, n: usize) -> u64 {
    let mut z: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |v: f64| {
        z ^= v.to_bits();
        z = z.wrapping_mul(0x0000_0100_0000_01B3);
    };
    for i in 0..n {
        h.x[i].iter().for_each(|&v| eat(v));
        match &h.f[i] {
            Some(f) => f.iter().for_each(|&v| eat(v)),
            None => eat(f64::NAN),
        }
    }
    z
}

/// The surrogate loop's planner: the initial design and each batch of
/// infill points from the evaluations so far. Holds a cache of tuned
/// hyperparameters (a memo of a pure function: the same picks with or
/// without it).
#[derive(Debug, Default)]
pub struct Surrogate {
    pub settings: SurrogateSettings,
    tuned: Mutex<BTreeMap<(usize, usize, u64), Array1<f64>>>,
}

/// The models of one pick, and the data they were fitted to.
struct Models {
    gps: Vec<Gp>,
    theta: Vec<Array1<f64>>,
    x: Vec<Vec<f64>>,
    /// Objectives scaled to [0, 1] over the successes; imputed for failures.
    y: Vec<Vec<f64>>,
    starts: usize,
}

impl Models {
    fn predict(&self, xs: &Array2<f64>) -> Vec<(Vec<f64>, Vec<f64>)> {
        let m = self.gps.len();
        let mut mu = vec![vec![0.0; m]; xs.nrows()];
        let mut sd = vec![vec![0.0; m]; xs.nrows()];
        for (k, gp) in self.gps.iter().enumerate() {
            match gp.predict_valvar(xs) {
                Ok((v, s2)) => {
                    for i in 0..xs.nrows() {
                        mu[i][k] = v[i];
                        sd[i][k] = s2[i].max(0.0).sqrt();
                    }
                }
                Err(_) => {
                    for i in 0..xs.nrows() {
                        mu[i][k] = f64::INFINITY;
                    }
                }
            }
        }
        mu.into_iter().zip(sd).collect()
    }

    /// The kriging believer: the prediction at `x` becomes data.
    fn believe(&mut self, x: &[f64]) {
        let pred = self.predict(&to_array(&[x.to_vec()]));
        self.x.push(x.to_vec());
        self.y.push(pred[0].0.clone());
        let xa = to_array(&self.x);
        for k in 0..self.gps.len() {
            let yk = Array1::from_iter(self.y.iter().map(|r| r[k]));
            if let Some(gp) = fit(&xa, &yk, Some(&self.theta[k]), self.starts) {
                self.gps[k] = gp;
            }
        }
    }
}

impl Surrogate {
    pub fn new(settings: SurrogateSettings) -> Self {
        Self {
            settings,
            tuned: Mutex::new(BTreeMap::new()),
        }
    }

    /// Hyperparameters for objective `k` tuned on the first `n` evaluations
    /// (`x`, scaled `y`), memoised.
    fn theta_for(
        &self,
        h: &History,
        n: usize,
        k: usize,
        x: &Array2<f64>,
        y: &Array1<f64>,
    ) -> Option<Array1<f64>> {
        let key = (n, k, fingerprint(h, n));
        if let Some(t) = self.tuned.lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Some(t);
        }
        let gp = fit(x, y, None, self.settings.likelihood_starts)?;
        let t = gp.theta().clone();
        if let Ok(mut c) = self.tuned.lock() {
            c.insert(key, t.clone());
        }
        Some(t)
    }

    /// Scaled objectives of the first `n` evaluations and the models fitted
    /// to them (failures imputed), or `None` with too few successes.
    fn models(&self, h: &History, n: usize) -> Option<Models> {
        let succ: Vec<usize> = (0..n).filter(|&i| h.f[i].is_some()).collect();
        if succ.len() < 3 {
            return None;
        }
        let m = h.f[succ[0]].as_ref()?.len();
        let mut lo = vec![f64::INFINITY; m];
        let mut hi = vec![f64::NEG_INFINITY; m];
        for &i in &succ {
            for k in 0..m {
                let v = h.f[i].as_ref()?[k];
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
        }
        let scale = |k: usize, v: f64| (v - lo[k]) / (hi[k] - lo[k]).max(1e-300);
        // The hyperparameters: tuned on the successes of the last tuning
        // point's prefix.
        let every = self.settings.retune_every.max(1);
        let first = self.settings.initial.min(n);
        let n_tune = first + (n - first) / every * every;
        let mut tune_succ: Vec<usize> = succ.iter().copied().filter(|&i| i < n_tune).collect();
        let mut n_tune = n_tune;
        if tune_succ.len() < 3 {
            tune_succ = succ.clone();
            n_tune = n;
        }
        let xs_s: Vec<Vec<f64>> = succ.iter().map(|&i| h.x[i].clone()).collect();
        let xa_s = to_array(&xs_s);
        let xt: Vec<Vec<f64>> = tune_succ.iter().map(|&i| h.x[i].clone()).collect();
        let xa_t = to_array(&xt);
        let mut theta = Vec::with_capacity(m);
        let mut gps = Vec::with_capacity(m);
        for k in 0..m {
            // Raw values: the tuning must depend on its prefix only (egobox
            // standardises y itself, so the scale does not matter to it).
            let yt = Array1::from_iter(
                tune_succ
                    .iter()
                    .map(|&i| h.f[i].as_ref().map_or(f64::NAN, |f| f[k])),
            );
            let t = self.theta_for(h, n_tune, k, &xa_t, &yt)?;
            let ys = Array1::from_iter(
                succ.iter()
                    .map(|&i| scale(k, h.f[i].as_ref().map_or(f64::NAN, |f| f[k]))),
            );
            gps.push(fit(&xa_s, &ys, Some(&t), 0)?);
            theta.push(t);
        }
        let mut models = Models {
            gps,
            theta,
            x: xs_s,
            y: succ
                .iter()
                .map(|&i| {
                    let f = h.f[i].as_ref().map_or(vec![f64::NAN; m], |f| f.clone());
                    (0..m).map(|k| scale(k, f[k])).collect()
                })
                .collect(),
            starts: self.settings.likelihood_starts,
        };
        // Failures: imputed by the models of the successes (thesis §7.3).
        let failed: Vec<Vec<f64>> = (0..n)
            .filter(|&i| h.f[i].is_none())
            .map(|i| h.x[i].clone())
            .collect();
        if !failed.is_empty() {
            let pred = models.predict(&to_array(&failed));
            for (x, (mu, _)) in failed.into_iter().zip(pred) {
                models.x.push(x);
                models.y.push(mu);
            }
            let xa = to_array(&models.x);
            for k in 0..m {
                let yk = Array1::from_iter(models.y.iter().map(|r| r[k]));
                if let Some(gp) = fit(&xa, &yk, Some(&models.theta[k]), 0) {
                    models.gps[k] = gp;
                }
            }
        }
        Some(models)
    }

    /// The next batch of infill points after the evaluations in `h` (all of
    /// them), at most `q`.
    pub fn infill(&self, d: usize, seed: u64, h: &History, q: usize) -> Vec<Vec<f64>> {
        let n = h.len();
        let mut rng = Rng::new(seed).fork(0x1F11 + n as u64);
        let Some(mut models) = self.models(h, n) else {
            // Too few successes for a model: random points (data all the same).
            return (0..q)
                .map(|_| (0..d).map(|_| rng.uniform()).collect())
                .collect();
        };
        let m = models.gps.len();
        // The front of the successes, scaled.
        let mut front: Vec<[f64; 2]> = {
            let ys: Vec<Vec<f64>> =
                models.y[..(0..n).filter(|&i| h.f[i].is_some()).count()].to_vec();
            non_dominated(&ys)
                .into_iter()
                .map(|i| [ys[i][0], ys[i].get(1).copied().unwrap_or(0.0)])
                .collect()
        };
        let front_x: Vec<Vec<f64>> = {
            let ns = (0..n).filter(|&i| h.f[i].is_some()).count();
            let ys = &models.y[..ns];
            non_dominated(ys)
                .into_iter()
                .map(|i| models.x[i].clone())
                .collect()
        };
        let r = [1.1, 1.1];
        let mut picks: Vec<Vec<f64>> = Vec::with_capacity(q);
        for _ in 0..q {
            let stairs = staircase(&front);
            let score = |models: &Models, xs: &[Vec<f64>]| -> Vec<f64> {
                let pred = models.predict(&to_array(xs));
                pred.into_iter()
                    .zip(xs)
                    .map(|((mu, sd), x)| {
                        // A point on top of a known one has no variance
                        // and would make the next fit singular.
                        let near = models.x.iter().any(|k| {
                            k.iter()
                                .zip(x)
                                .map(|(a, b)| (a - b).abs())
                                .fold(0.0, f64::max)
                                < 1e-6
                        });
                        if near || m < 2 {
                            0.0
                        } else {
                            ehvi_2d([mu[0], mu[1]], [sd[0], sd[1]], &stairs, r)
                        }
                    })
                    .collect()
            };
            // Candidates: uniform, plus perturbations of the front's points.
            let mut cand: Vec<Vec<f64>> = (0..self.settings.candidates)
                .map(|_| (0..d).map(|_| rng.uniform()).collect())
                .collect();
            for fx in &front_x {
                for _ in 0..10 {
                    cand.push(
                        fx.iter()
                            .map(|&v| (v + 0.05 * rng.normal()).clamp(0.0, 1.0))
                            .collect(),
                    );
                }
            }
            let scores: Vec<f64> = cand
                .par_chunks(256)
                .flat_map_iter(|c| score(&models, c))
                .collect();
            let mut order: Vec<usize> = (0..cand.len()).collect();
            order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
            // Local refinement of the best three: shrinking Gaussian steps.
            let mut best: Vec<(Vec<f64>, f64)> = order
                .iter()
                .take(3)
                .map(|&i| (cand[i].clone(), scores[i]))
                .collect();
            let mut step = 0.05;
            for _ in 0..self.settings.local_rounds {
                let mut trial: Vec<Vec<f64>> = Vec::new();
                for (x, _) in &best {
                    for _ in 0..8 {
                        trial.push(
                            x.iter()
                                .map(|&v| (v + step * rng.normal()).clamp(0.0, 1.0))
                                .collect(),
                        );
                    }
                }
                let s = score(&models, &trial);
                let mut improved = false;
                for (j, (x, sx)) in best.iter_mut().enumerate() {
                    for t in 0..8 {
                        let k = j * 8 + t;
                        if s[k] > *sx {
                            *sx = s[k];
                            *x = trial[k].clone();
                            improved = true;
                        }
                    }
                }
                if !improved {
                    step *= 0.5;
                }
            }
            best.sort_by(|a, b| b.1.total_cmp(&a.1));
            let x = if best.first().is_some_and(|b| b.1 > 0.0) {
                best[0].0.clone()
            } else {
                // No expected improvement anywhere: the most uncertain
                // candidate (exploration), else a random point.
                let pred = models.predict(&to_array(&cand));
                let i = (0..cand.len())
                    .max_by(|&a, &b| {
                        pred[a]
                            .1
                            .iter()
                            .sum::<f64>()
                            .total_cmp(&pred[b].1.iter().sum::<f64>())
                    })
                    .unwrap_or(0);
                cand[i].clone()
            };
            if q > 1 {
                let pred = models.predict(&to_array(std::slice::from_ref(&x)));
                let mu = &pred[0].0;
                front.push([mu[0], mu.get(1).copied().unwrap_or(0.0)]);
                models.believe(&x);
            }
            picks.push(x);
        }
        picks
    }

    /// The whole loop on `problem`: the design, then batches to the budget,
    /// each batch evaluated in parallel. Every evaluation, in order.
    pub fn run(&self, problem: &dyn Problem, seed: u64) -> History {
        let s = &self.settings;
        let d = problem.dim();
        let mut h = History::default();
        let mut todo = initial_design(s.initial.min(s.evaluations), d, seed);
        while !todo.is_empty() {
            let fs: Vec<Option<Vec<f64>>> = todo.par_iter().map(|x| problem.evaluate(x)).collect();
            for (x, f) in todo.into_iter().zip(fs) {
                h.push(x, f.filter(|v| v.iter().all(|y| y.is_finite())));
            }
            let q = s.batch.max(1).min(s.evaluations.saturating_sub(h.len()));
            todo = if q == 0 {
                Vec::new()
            } else {
                self.infill(d, seed, &h, q)
            };
        }
        h
    }
}
