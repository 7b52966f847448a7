//! Summary statistics.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSd {
    pub mean: f64,
    pub sd: f64,
    pub n: usize,
}

/// Mean and sample standard deviation of the finite values.
pub fn mean_sd(v: impl IntoIterator<Item = f64>) -> Option<MeanSd> {
    let (mut n, mut mean, mut m2) = (0usize, 0.0, 0.0);
    for x in v.into_iter().filter(|x| x.is_finite()) {
        n += 1;
        let d = x - mean;
        mean += d / n as f64;
        m2 += d * (x - mean);
    }
    (n > 0).then(|| MeanSd {
        mean,
        sd: if n > 1 {
            (m2 / (n - 1) as f64).sqrt()
        } else {
            0.0
        },
        n,
    })
}

/// Mean and population standard deviation (divides by n, not n − 1) of
/// every value, in two passes: the force calibration's noise and the zero
/// levels, whose figures in calibration files must not move (iDAQ's rule).
pub fn mean_sd_population<I>(v: I) -> Option<MeanSd>
where
    I: IntoIterator<Item = f64>,
    I::IntoIter: Clone,
{
    let v = v.into_iter();
    let n = v.clone().count();
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let mean = v.clone().sum::<f64>() / nf;
    let var = v.map(|x| (x - mean).powi(2)).sum::<f64>() / nf;
    Some(MeanSd {
        mean,
        sd: var.sqrt(),
        n,
    })
}

/// Indices of `t` inside `[from_s, to_s]` (t sorted).
pub fn window(t: &[f64], from_s: f64, to_s: f64) -> std::ops::Range<usize> {
    let a = t.partition_point(|&x| x < from_s);
    let b = t.partition_point(|&x| x <= to_s);
    a..b.max(a)
}

/// Local extrema of `v` that stand out by at least `prominence` from the
/// neighbouring opposite extrema: (index, is_peak).
pub fn peaks_and_troughs(v: &[f64], prominence: f64) -> Vec<(usize, bool)> {
    let mut out = Vec::new();
    if v.len() < 3 {
        return out;
    }
    // Hysteresis: look for a peak until the value falls `prominence` below
    // the running maximum, then for a trough, and so on.
    let mut looking_for_peak = true;
    let (mut best_i, mut best_v) = (0usize, v[0]);
    let mut started = false;
    for (i, &x) in v.iter().enumerate() {
        if !x.is_finite() {
            continue;
        }
        if !started {
            best_i = i;
            best_v = x;
            started = true;
            continue;
        }
        if looking_for_peak {
            if x > best_v {
                best_i = i;
                best_v = x;
            } else if best_v - x >= prominence {
                out.push((best_i, true));
                looking_for_peak = false;
                best_i = i;
                best_v = x;
            }
        } else if x < best_v {
            best_i = i;
            best_v = x;
        } else if x - best_v >= prominence {
            out.push((best_i, false));
            looking_for_peak = true;
            best_i = i;
            best_v = x;
        }
    }
    out
}

/// The median, `None` for an empty slice; sorts `v` (NaNs last, by `total_cmp`).
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// iDAQ's "Mean & Eggers" over a span of a run's signals.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowStats {
    /// The span, its ends in order.
    pub from_s: f64,
    pub to_s: f64,
    /// The samples inside it.
    pub range: std::ops::Range<usize>,
    pub velocity: Option<MeanSd>,
    pub force: Option<MeanSd>,
    /// Velocity peaks (`true`) and troughs, indices into the whole series,
    /// a swing counting when it exceeds the span's velocity SD.
    pub velocity_extrema: Vec<(usize, bool)>,
}

/// The mean window's statistic, one rule for the app and the saved run:
/// the span's ends may come in either order; fewer than two samples inside
/// it is no window (`None`: a spread and a swing need two).
pub fn window_stats(
    t_s: &[f64],
    velocity_m_s: &[f64],
    force_n: &[f64],
    from_s: f64,
    to_s: f64,
) -> Option<WindowStats> {
    let (a, b) = if from_s <= to_s {
        (from_s, to_s)
    } else {
        (to_s, from_s)
    };
    let r = window(t_s, a, b);
    if r.len() < 2 {
        return None;
    }
    let velocity = mean_sd(velocity_m_s[r.clone()].iter().copied());
    let force = mean_sd(force_n[r.clone()].iter().copied());
    let sd = velocity.map(|m| m.sd).unwrap_or(0.0);
    let velocity_extrema = peaks_and_troughs(&velocity_m_s[r.clone()], sd.max(1e-6))
        .into_iter()
        .map(|(i, peak)| (r.start + i, peak))
        .collect();
    Some(WindowStats {
        from_s: a,
        to_s: b,
        range: r,
        velocity,
        force,
        velocity_extrema,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_sd_known() {
        let m = mean_sd([2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert!((m.mean - 5.0).abs() < 1e-12);
        assert!((m.sd - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert!(mean_sd([f64::NAN]).is_none());
    }

    #[test]
    fn peaks_of_a_sine() {
        let v: Vec<f64> = (0..1000)
            .map(|i| (i as f64 * 0.02 * std::f64::consts::PI).sin())
            .collect();
        let p = peaks_and_troughs(&v, 0.5);
        let peaks: Vec<usize> = p.iter().filter(|x| x.1).map(|x| x.0).collect();
        assert_eq!(peaks, vec![25, 125, 225, 325, 425, 525, 625, 725, 825, 925]);
        assert_eq!(window(&[0.0, 1.0, 2.0, 3.0], 0.5, 2.0), 1..3);
    }
}
