//! Zitzler–Deb–Thiele test problems (Zitzler, Deb & Thiele 2000) with known
//! Pareto fronts, to check the optimisers against the truth: ZDT1 (convex
//! front f2 = 1 − √f1) and ZDT2 (concave front f2 = 1 − f1²), both with
//! the front at x2..xd = 0.

use super::problem::Problem;

fn g(x: &[f64]) -> f64 {
    let d = x.len();
    1.0 + 9.0 * x[1..].iter().sum::<f64>() / (d - 1) as f64
}

/// ZDT1 in `d` variables (d ≥ 2).
#[derive(Debug, Clone, Copy)]
pub struct Zdt1 {
    pub d: usize,
}

impl Problem for Zdt1 {
    fn dim(&self) -> usize {
        self.d
    }
    fn evaluate(&self, x: &[f64]) -> Option<Vec<f64>> {
        let f1 = x[0];
        let g = g(x);
        Some(vec![f1, g * (1.0 - (f1 / g).sqrt())])
    }
}

impl Zdt1 {
    /// `n` points of the true front, evenly spaced in f1.
    pub fn true_front(n: usize) -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| {
                let f1 = i as f64 / (n - 1) as f64;
                vec![f1, 1.0 - f1.sqrt()]
            })
            .collect()
    }
}

/// ZDT2 in `d` variables (d ≥ 2).
#[derive(Debug, Clone, Copy)]
pub struct Zdt2 {
    pub d: usize,
}

impl Problem for Zdt2 {
    fn dim(&self) -> usize {
        self.d
    }
    fn evaluate(&self, x: &[f64]) -> Option<Vec<f64>> {
        let f1 = x[0];
        let g = g(x);
        Some(vec![f1, g * (1.0 - (f1 / g).powi(2))])
    }
}

impl Zdt2 {
    pub fn true_front(n: usize) -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| {
                let f1 = i as f64 / (n - 1) as f64;
                vec![f1, 1.0 - f1 * f1]
            })
            .collect()
    }
}
