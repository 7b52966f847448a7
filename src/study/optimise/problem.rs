//! The interface every optimiser here works on: m objectives, all to be
//! minimised, of a point in the unit box `[0, 1]^d` (a problem scales the
//! box to its own bounds). A failed evaluation is `None`, data for the
//! optimiser rather than a panic.

pub trait Problem: Sync {
    /// The number of design variables d.
    fn dim(&self) -> usize;
    /// The number of objectives m.
    fn objectives(&self) -> usize {
        2
    }
    /// The objectives at `x ∈ [0, 1]^d`, or `None` when the evaluation
    /// failed.
    fn evaluate(&self, x: &[f64]) -> Option<Vec<f64>>;
}

/// Every evaluation of a run: the point and what came out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct History {
    pub x: Vec<Vec<f64>>,
    pub f: Vec<Option<Vec<f64>>>,
}

impl History {
    pub fn push(&mut self, x: Vec<f64>, f: Option<Vec<f64>>) {
        self.x.push(x);
        self.f.push(f);
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// The objectives of the successful evaluations.
    pub fn successes(&self) -> Vec<Vec<f64>> {
        self.f.iter().flatten().cloned().collect()
    }

    /// The non-dominated objective vectors of the successful evaluations
    /// (of the first `n` evaluations).
    pub fn front(&self, n: usize) -> Vec<Vec<f64>> {
        let f: Vec<Vec<f64>> = self.f.iter().take(n).flatten().cloned().collect();
        super::pareto::non_dominated(&f)
            .into_iter()
            .map(|i| f[i].clone())
            .collect()
    }
}
