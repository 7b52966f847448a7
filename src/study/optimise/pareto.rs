//! Pareto fronts of minimisation problems: non-dominated sorting (Deb et
//! al. 2002), crowding distance, the 2-D hypervolume and the distances
//! between fronts (generational distance, inverted generational distance)
//! by which the surrogate's front is compared with a direct search's.

/// `a` dominates `b` (minimisation): no worse in every objective, better
/// in one.
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    let mut better = false;
    for (x, y) in a.iter().zip(b) {
        if x > y {
            return false;
        }
        if x < y {
            better = true;
        }
    }
    better
}

/// Fast non-dominated sort: the indices of `f` in fronts, best first
/// (Deb et al. 2002, O(m n²)).
pub fn non_dominated_sort(f: &[Vec<f64>]) -> Vec<Vec<usize>> {
    let n = f.len();
    let mut dominated_by: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut count = vec![0usize; n];
    for i in 0..n {
        for j in i + 1..n {
            if dominates(&f[i], &f[j]) {
                dominated_by[i].push(j);
                count[j] += 1;
            } else if dominates(&f[j], &f[i]) {
                dominated_by[j].push(i);
                count[i] += 1;
            }
        }
    }
    let mut fronts = Vec::new();
    let mut current: Vec<usize> = (0..n).filter(|&i| count[i] == 0).collect();
    while !current.is_empty() {
        let mut next = Vec::new();
        for &i in &current {
            for &j in &dominated_by[i] {
                count[j] -= 1;
                if count[j] == 0 {
                    next.push(j);
                }
            }
        }
        next.sort_unstable();
        fronts.push(current);
        current = next;
    }
    fronts
}

/// The indices of the non-dominated points of `f` (duplicates kept once:
/// the first of equal points).
pub fn non_dominated(f: &[Vec<f64>]) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::new();
    for i in 0..f.len() {
        if f[i].iter().any(|v| !v.is_finite()) {
            continue;
        }
        let beaten = (0..f.len()).any(|j| j != i && dominates(&f[j], &f[i]));
        let duplicate = out.iter().any(|&k| f[k] == f[i]);
        if !beaten && !duplicate {
            out.push(i);
        }
    }
    out
}

/// Crowding distance of each member of one front (`front` indexes `f`);
/// the extremes of every objective get infinity.
pub fn crowding_distance(f: &[Vec<f64>], front: &[usize]) -> Vec<f64> {
    let n = front.len();
    let mut d = vec![0.0; n];
    if n == 0 {
        return d;
    }
    let m = f[front[0]].len();
    for k in 0..m {
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| f[front[a]][k].total_cmp(&f[front[b]][k]));
        let lo = f[front[order[0]]][k];
        let hi = f[front[order[n - 1]]][k];
        d[order[0]] = f64::INFINITY;
        d[order[n - 1]] = f64::INFINITY;
        let span = hi - lo;
        if span <= 0.0 {
            continue;
        }
        for w in 1..n.saturating_sub(1) {
            d[order[w]] += (f[front[order[w + 1]]][k] - f[front[order[w - 1]]][k]) / span;
        }
    }
    d
}

/// The hypervolume dominated by the 2-D points `f` within the reference
/// point `r` (minimisation; points not better than `r` in both objectives
/// add nothing).
pub fn hypervolume_2d(f: &[[f64; 2]], r: [f64; 2]) -> f64 {
    let p: Vec<[f64; 2]> = f
        .iter()
        .copied()
        .filter(|q| q[0] < r[0] && q[1] < r[1])
        .collect();
    // The staircase of non-dominated points, f1 ascending: each step is
    // a rectangle up to the next step's f1 and the reference's f2.
    let stairs = staircase(&p);
    let mut hv = 0.0;
    for (i, q) in stairs.iter().enumerate() {
        let right = stairs.get(i + 1).map(|s| s[0]).unwrap_or(r[0]);
        hv += (right - q[0]) * (r[1] - q[1]);
    }
    hv
}

/// The 2-D non-dominated points of `p` sorted by f1 ascending (f2
/// descending).
pub fn staircase(p: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut s: Vec<[f64; 2]> = p
        .iter()
        .copied()
        .filter(|q| q[0].is_finite() && q[1].is_finite())
        .collect();
    s.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let mut out: Vec<[f64; 2]> = Vec::new();
    for q in s {
        if out.last().is_none_or(|l| q[1] < l[1]) {
            out.push(q);
        }
    }
    out
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Mean distance from each point of `from` to its nearest in `to`.
fn mean_nearest(from: &[Vec<f64>], to: &[Vec<f64>]) -> f64 {
    if from.is_empty() || to.is_empty() {
        return f64::INFINITY;
    }
    from.iter()
        .map(|a| to.iter().map(|b| dist(a, b)).fold(f64::INFINITY, f64::min))
        .sum::<f64>()
        / from.len() as f64
}

/// Generational distance: how far the found front `found` lies from the
/// reference front `reference` (mean nearest distance, Van Veldhuizen's
/// p = 1 form). Blind to a found front that covers only part of the
/// reference.
pub fn generational_distance(found: &[Vec<f64>], reference: &[Vec<f64>]) -> f64 {
    mean_nearest(found, reference)
}

/// Inverted generational distance: the mean distance from each point of
/// the reference front to the nearest found point, so it counts both
/// convergence and coverage (a front bunched at one end scores badly).
pub fn igd(found: &[Vec<f64>], reference: &[Vec<f64>]) -> f64 {
    mean_nearest(reference, found)
}
