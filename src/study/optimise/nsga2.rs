//! NSGA-II (Deb, Pratap, Agarwal & Meyarivan 2002) on the true model: fast
//! non-dominated sort, crowding distance, binary tournament, simulated
//! binary crossover (SBX) and polynomial mutation, on the unit box.
//!
//! Written as a replay: generation k+1 is a pure function of the settings,
//! the seed and the evaluations of generations 0..=k, so the study can plan
//! one generation at a time from what is finished (and a resumed study
//! plans the same generations). A failed evaluation ranks behind every
//! successful one.

use super::pareto::{crowding_distance, non_dominated_sort};
use super::problem::{History, Problem};
use crate::rng::Rng;
use rayon::prelude::*;

#[derive(Debug, Clone, PartialEq)]
pub struct Nsga2Settings {
    /// Population size (even).
    pub population: usize,
    /// Total evaluations, the initial population included.
    pub evaluations: usize,
    pub crossover_probability: f64,
    /// SBX distribution index (Deb's 15–20: children near their parents).
    pub crossover_eta: f64,
    /// Per-variable mutation probability; `None` = 1/d.
    pub mutation_probability: Option<f64>,
    pub mutation_eta: f64,
}

impl Default for Nsga2Settings {
    fn default() -> Self {
        Self {
            population: 50,
            evaluations: 5000,
            crossover_probability: 0.9,
            crossover_eta: 15.0,
            mutation_probability: None,
            mutation_eta: 20.0,
        }
    }
}

/// Objectives for ranking: a failure is worse than anything.
fn ranked_f(f: &Option<Vec<f64>>, m: usize) -> Vec<f64> {
    f.clone().unwrap_or_else(|| vec![f64::INFINITY; m])
}

/// Survivor selection of `n` from `pool` (indices into `xs`/`fs`) by rank,
/// then crowding distance (largest first): the indices kept, with each
/// one's rank and crowding.
fn select(fs: &[Vec<f64>], pool: &[usize], n: usize) -> Vec<(usize, usize, f64)> {
    let sub: Vec<Vec<f64>> = pool.iter().map(|&i| fs[i].clone()).collect();
    let fronts = non_dominated_sort(&sub);
    let mut out = Vec::with_capacity(n);
    for (rank, front) in fronts.iter().enumerate() {
        let cd = crowding_distance(&sub, front);
        let mut members: Vec<(usize, f64)> = front.iter().copied().zip(cd).collect();
        if out.len() + members.len() > n {
            // Stable: ties in crowding keep pool order.
            members.sort_by(|a, b| b.1.total_cmp(&a.1));
            members.truncate(n - out.len());
        }
        for (k, c) in members {
            out.push((pool[k], rank, c));
        }
        if out.len() >= n {
            break;
        }
    }
    out
}

fn tournament(rng: &mut Rng, pop: &[(usize, usize, f64)]) -> usize {
    let a = &pop[(rng.next_u64() % pop.len() as u64) as usize];
    let b = &pop[(rng.next_u64() % pop.len() as u64) as usize];
    // Crowded comparison: lower rank, then larger crowding distance.
    if a.1 < b.1 || (a.1 == b.1 && a.2 > b.2) {
        a.0
    } else {
        b.0
    }
}

/// SBX on the unit interval (Deb & Agrawal 1995, bounded form of Deb 2002's
/// code).
fn sbx(rng: &mut Rng, p1: &[f64], p2: &[f64], eta: f64, prob: f64) -> (Vec<f64>, Vec<f64>) {
    let (mut c1, mut c2) = (p1.to_vec(), p2.to_vec());
    if !rng.chance(prob) {
        return (c1, c2);
    }
    for i in 0..p1.len() {
        if !rng.chance(0.5) || (p1[i] - p2[i]).abs() < 1e-14 {
            continue;
        }
        let (y1, y2) = if p1[i] < p2[i] {
            (p1[i], p2[i])
        } else {
            (p2[i], p1[i])
        };
        let (lo, hi) = (0.0, 1.0);
        let u = rng.uniform();
        let child = |beta: f64| {
            let alpha = 2.0 - beta.powf(-(eta + 1.0));
            if u <= 1.0 / alpha {
                (u * alpha).powf(1.0 / (eta + 1.0))
            } else {
                (1.0 / (2.0 - u * alpha)).powf(1.0 / (eta + 1.0))
            }
        };
        let bq1 = child(1.0 + 2.0 * (y1 - lo) / (y2 - y1));
        let a = (0.5 * ((y1 + y2) - bq1 * (y2 - y1))).clamp(lo, hi);
        let bq2 = child(1.0 + 2.0 * (hi - y2) / (y2 - y1));
        let b = (0.5 * ((y1 + y2) + bq2 * (y2 - y1))).clamp(lo, hi);
        if rng.chance(0.5) {
            c1[i] = b;
            c2[i] = a;
        } else {
            c1[i] = a;
            c2[i] = b;
        }
    }
    (c1, c2)
}

/// Polynomial mutation on the unit interval (Deb 2002's bounded form).
fn mutate(rng: &mut Rng, x: &mut [f64], eta: f64, prob: f64) {
    for v in x.iter_mut() {
        if !rng.chance(prob) {
            continue;
        }
        let y = *v;
        let (d1, d2) = (y, 1.0 - y);
        let u = rng.uniform();
        let p = 1.0 / (eta + 1.0);
        let dq = if u < 0.5 {
            let xy = 1.0 - d1;
            let val = 2.0 * u + (1.0 - 2.0 * u) * xy.powf(eta + 1.0);
            val.powf(p) - 1.0
        } else {
            let xy = 1.0 - d2;
            let val = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * xy.powf(eta + 1.0);
            1.0 - val.powf(p)
        };
        *v = (y + dq).clamp(0.0, 1.0);
    }
}

/// The points of generation `k` given the evaluations of generations
/// `0..k` in order (`history.len()` = k × population, the last generation
/// possibly cut short by the budget). Generation 0 is uniform random.
pub fn next_generation(
    s: &Nsga2Settings,
    d: usize,
    m: usize,
    seed: u64,
    history: &History,
) -> Vec<Vec<f64>> {
    let n = s.population.max(2);
    let k = history.len().div_ceil(n);
    let remaining = s.evaluations.saturating_sub(history.len());
    let size = n.min(remaining);
    let root = Rng::new(seed);
    if k == 0 {
        let mut rng = root.fork(0);
        return (0..size)
            .map(|_| (0..d).map(|_| rng.uniform()).collect())
            .collect();
    }
    let fs: Vec<Vec<f64>> = history.f.iter().map(|f| ranked_f(f, m)).collect();
    // Replay the survivor selections: P0 = generation 0, P_{j} = best n of
    // P_{j−1} ∪ generation j.
    let mut pop: Vec<(usize, usize, f64)> =
        select(&fs, &(0..n.min(fs.len())).collect::<Vec<_>>(), n);
    for j in 1..k {
        let lo = j * n;
        let hi = ((j + 1) * n).min(fs.len());
        let mut pool: Vec<usize> = pop.iter().map(|p| p.0).collect();
        pool.extend(lo..hi);
        pop = select(&fs, &pool, n);
    }
    let mut rng = root.fork(k as u64);
    let pm = s.mutation_probability.unwrap_or(1.0 / d as f64);
    let mut out = Vec::with_capacity(size);
    while out.len() < size {
        let a = tournament(&mut rng, &pop);
        let b = tournament(&mut rng, &pop);
        let (mut c1, mut c2) = sbx(
            &mut rng,
            &history.x[a],
            &history.x[b],
            s.crossover_eta,
            s.crossover_probability,
        );
        mutate(&mut rng, &mut c1, s.mutation_eta, pm);
        mutate(&mut rng, &mut c2, s.mutation_eta, pm);
        out.push(c1);
        if out.len() < size {
            out.push(c2);
        }
    }
    out
}

/// NSGA-II on `problem` for the whole budget, each generation evaluated in
/// parallel: every evaluation, in order.
pub fn run(problem: &dyn Problem, s: &Nsga2Settings, seed: u64) -> History {
    let (d, m) = (problem.dim(), problem.objectives());
    let mut h = History::default();
    while h.len() < s.evaluations {
        let generation = next_generation(s, d, m, seed, &h);
        if generation.is_empty() {
            break;
        }
        let fs: Vec<Option<Vec<f64>>> =
            generation.par_iter().map(|x| problem.evaluate(x)).collect();
        for (x, f) in generation.into_iter().zip(fs) {
            h.push(x, f);
        }
    }
    h
}
