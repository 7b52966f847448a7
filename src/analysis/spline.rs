//! Cubic spline interpolation: natural splines, and not-a-knot splines for
//! when the ends matter.
//!
//! Used to resample non-uniform video frame times onto a uniform fine grid
//! (thesis §4.4: "the Axz array is then re-sampled, in the time-dimension
//! using a cubic spline interpolation") and to take time derivatives of the
//! interpolant analytically instead of by finite differences.
//!
//! The natural spline has zero second derivative at both end knots. That is
//! exact for data whose curvature really vanishes there (a sine sampled from
//! one zero to another) and otherwise costs an O(1) error in the second
//! derivative and O(h) in the slope at the ends, decaying by a factor of
//! about 2 − √3 ≈ 0.27 per knot into the interior, where the spline is
//! fourth-order accurate again. The not-a-knot spline (Matlab's `spline`)
//! is exact for cubics and has no such end layer, which matters when
//! accelerations are read off the spline (the Lighthill forces).
//!
//! Outside the knot range both continue as the straight line through the
//! end knot with the end slope.

use thiserror::Error;

/// Why a spline or grid could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SplineError {
    #[error("a spline needs at least 2 knots, got {0}")]
    TooFewKnots(usize),
    #[error("{x} knot positions but {y} knot values")]
    LengthMismatch { x: usize, y: usize },
    #[error("knot {index} is not a finite number")]
    NonFinite { index: usize },
    #[error("knot positions must increase strictly (knot {index} does not)")]
    NotIncreasing { index: usize },
    #[error("invalid grid: {0}")]
    InvalidGrid(&'static str),
}

/// Value and first two derivatives of the spline at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplinePoint {
    pub value: f64,
    pub first: f64,
    pub second: f64,
}

/// A natural cubic spline through `(x[i], y[i])`, stored as knot values and
/// knot second derivatives `m` (the usual "moment" form).
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    m: Vec<f64>,
    /// Integral from `x[0]` to `x[i]`, for `integral_to`.
    cumulative: Vec<f64>,
}

/// End conditions of the interpolating cubic spline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EndCondition {
    /// Zero second derivative at both ends.
    #[default]
    Natural,
    /// Third derivative continuous at the second and last-but-one knots
    /// (Matlab's `spline` default): exact for cubics, and so without the
    /// O(1) curvature error the natural condition makes at the ends of data
    /// that is curved there. Three knots give the parabola.
    NotAKnot,
}

impl CubicSpline {
    /// Builds the natural spline. Knot positions must be finite and strictly
    /// increasing; at least two knots (two give the straight line).
    pub fn natural(x: &[f64], y: &[f64]) -> Result<Self, SplineError> {
        Self::new(x, y, EndCondition::Natural)
    }

    /// Builds the not-a-knot spline (see `EndCondition::NotAKnot`).
    pub fn not_a_knot(x: &[f64], y: &[f64]) -> Result<Self, SplineError> {
        Self::new(x, y, EndCondition::NotAKnot)
    }

    pub fn new(x: &[f64], y: &[f64], end: EndCondition) -> Result<Self, SplineError> {
        check_knots(x, y, 2)?;
        let n = x.len();

        let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        let mut m = vec![0.0; n];
        if n == 3 && end == EndCondition::NotAKnot {
            // One cubic piece would be underdetermined: the parabola.
            let c = 2.0 * ((y[2] - y[1]) / h[1] - (y[1] - y[0]) / h[0]) / (h[0] + h[1]);
            m.fill(c);
        } else if n > 2 {
            // Tridiagonal system for the interior moments m[1..n-1] (row j is
            // knot j + 1), solved by the Thomas algorithm: the rows are
            // diagonally dominant, so no pivoting is needed.
            let k = n - 2;
            let mut lower = vec![0.0; k];
            let mut diag = vec![0.0; k];
            let mut upper = vec![0.0; k];
            let mut rhs = vec![0.0; k];
            for j in 0..k {
                let (h0, h1) = (h[j], h[j + 1]);
                lower[j] = h0;
                diag[j] = 2.0 * (h0 + h1);
                upper[j] = h1;
                rhs[j] = 6.0 * ((y[j + 2] - y[j + 1]) / h1 - (y[j + 1] - y[j]) / h0);
            }
            if end == EndCondition::NotAKnot {
                // Eliminate m[0] = ((h0 + h1) m[1] − h0 m[2]) / h1 from the
                // first row, and the mirror image from the last.
                let (h0, h1) = (h[0], h[1]);
                diag[0] += h0 * (h0 + h1) / h1;
                upper[0] -= h0 * h0 / h1;
                let (a, b) = (h[n - 3], h[n - 2]);
                diag[k - 1] += b * (a + b) / a;
                lower[k - 1] -= b * b / a;
            }
            for j in 1..k {
                let factor = lower[j] / diag[j - 1];
                diag[j] -= factor * upper[j - 1];
                rhs[j] -= factor * rhs[j - 1];
            }
            m[k] = rhs[k - 1] / diag[k - 1];
            for j in (0..k - 1).rev() {
                m[j + 1] = (rhs[j] - upper[j] * m[j + 2]) / diag[j];
            }
            if end == EndCondition::NotAKnot {
                m[0] = ((h[0] + h[1]) * m[1] - h[0] * m[2]) / h[1];
                let (a, b) = (h[n - 3], h[n - 2]);
                m[n - 1] = ((a + b) * m[n - 2] - b * m[n - 3]) / a;
            }
        }

        let mut cumulative = Vec::with_capacity(n);
        cumulative.push(0.0);
        for i in 0..n - 1 {
            let piece = h[i] * (y[i] + y[i + 1]) / 2.0 - h[i].powi(3) * (m[i] + m[i + 1]) / 24.0;
            cumulative.push(cumulative[i] + piece);
        }

        Ok(Self {
            x: x.to_vec(),
            y: y.to_vec(),
            m,
            cumulative,
        })
    }

    /// Knot positions.
    pub fn knots(&self) -> &[f64] {
        &self.x
    }

    /// Knot second derivatives (zero at both ends for the natural spline).
    pub fn moments(&self) -> &[f64] {
        &self.m
    }

    /// Index of the interval holding `x` (clamped to the end intervals).
    fn interval(&self, x: f64) -> usize {
        let idx = self.x.partition_point(|&k| k <= x);
        idx.saturating_sub(1).min(self.x.len() - 2)
    }

    fn eval_in(&self, i: usize, x: f64) -> SplinePoint {
        let (x0, x1) = (self.x[i], self.x[i + 1]);
        let (y0, y1) = (self.y[i], self.y[i + 1]);
        let h = x1 - x0;
        let slope = (y1 - y0) / h;
        if x < self.x[0] || x > self.x[self.x.len() - 1] {
            // Straight-line continuation beyond the ends.
            let (xe, ye, se) = if x < self.x[0] {
                (x0, y0, slope - h * (2.0 * self.m[i] + self.m[i + 1]) / 6.0)
            } else {
                (x1, y1, slope + h * (self.m[i] + 2.0 * self.m[i + 1]) / 6.0)
            };
            return SplinePoint {
                value: ye + se * (x - xe),
                first: se,
                second: 0.0,
            };
        }
        let (m0, m1) = (self.m[i], self.m[i + 1]);
        let t = x - x0;
        let u = x1 - x;
        SplinePoint {
            value: (m0 * u.powi(3) + m1 * t.powi(3)) / (6.0 * h)
                + (y0 / h - m0 * h / 6.0) * u
                + (y1 / h - m1 * h / 6.0) * t,
            first: (m1 * t * t - m0 * u * u) / (2.0 * h) + slope - (m1 - m0) * h / 6.0,
            second: (m0 * u + m1 * t) / h,
        }
    }

    /// Value and first and second derivatives at `x`.
    pub fn evaluate(&self, x: f64) -> SplinePoint {
        self.eval_in(self.interval(x), x)
    }

    pub fn value(&self, x: f64) -> f64 {
        self.evaluate(x).value
    }

    pub fn first_derivative(&self, x: f64) -> f64 {
        self.evaluate(x).first
    }

    pub fn second_derivative(&self, x: f64) -> f64 {
        self.evaluate(x).second
    }

    /// Evaluates at many points given in ascending order, in linear time (a
    /// walking cursor instead of one binary search per point). Unsorted input
    /// still gives correct values, only slower.
    pub fn evaluate_sorted(&self, xs: &[f64]) -> Vec<SplinePoint> {
        walk_sorted(&self.x, xs, |x| self.interval(x), |i, x| self.eval_in(i, x))
    }

    /// Integral of the spline from the first knot to `x` (negative for `x`
    /// before the first knot); exact for the piecewise cubic.
    pub fn integral_to(&self, x: f64) -> f64 {
        let n = self.x.len();
        if x <= self.x[0] {
            let p = self.evaluate(x);
            // Trapezoid of the straight continuation is exact.
            return -(self.x[0] - x) * (p.value + self.y[0]) / 2.0;
        }
        if x >= self.x[n - 1] {
            let p = self.evaluate(x);
            return self.cumulative[n - 1] + (x - self.x[n - 1]) * (p.value + self.y[n - 1]) / 2.0;
        }
        let i = self.interval(x);
        let (x0, x1) = (self.x[i], self.x[i + 1]);
        let h = x1 - x0;
        let (m0, m1) = (self.m[i], self.m[i + 1]);
        let t = x - x0;
        let u = x1 - x;
        self.cumulative[i]
            + m0 * (h.powi(4) - u.powi(4)) / (24.0 * h)
            + m1 * t.powi(4) / (24.0 * h)
            + (self.y[i] / h - m0 * h / 6.0) * (h * h - u * u) / 2.0
            + (self.y[i + 1] / h - m1 * h / 6.0) * t * t / 2.0
    }

    /// Integral of the spline over `[a, b]`.
    pub fn integral(&self, a: f64, b: f64) -> f64 {
        self.integral_to(b) - self.integral_to(a)
    }
}

/// Knots an interpolating spline can go through: as many values as
/// positions, at least `min`, all finite, positions strictly increasing.
pub(crate) fn check_knots(x: &[f64], y: &[f64], min: usize) -> Result<(), SplineError> {
    if x.len() != y.len() {
        return Err(SplineError::LengthMismatch {
            x: x.len(),
            y: y.len(),
        });
    }
    if x.len() < min {
        return Err(SplineError::TooFewKnots(x.len()));
    }
    if let Some(index) = x
        .iter()
        .zip(y)
        .position(|(a, b)| !a.is_finite() || !b.is_finite())
    {
        return Err(SplineError::NonFinite { index });
    }
    if let Some(i) = x.windows(2).position(|w| w[1] <= w[0]) {
        return Err(SplineError::NotIncreasing { index: i + 1 });
    }
    Ok(())
}

/// Resamples the series `(x, y)` onto `new_x` with a natural cubic spline.
pub fn resample(x: &[f64], y: &[f64], new_x: &[f64]) -> Result<Vec<f64>, SplineError> {
    let spline = CubicSpline::natural(x, y)?;
    Ok(spline
        .evaluate_sorted(new_x)
        .into_iter()
        .map(|p| p.value)
        .collect())
}

/// A uniform grid from `start` to exactly `end` with spacing at most
/// `1 / rate_hz` (the spacing is shrunk so that the last sample lands on `end`,
/// which keeps means over a trimmed record of whole cycles exact).
pub fn uniform_grid(start: f64, end: f64, rate_hz: f64) -> Result<Vec<f64>, SplineError> {
    if !start.is_finite() || !end.is_finite() {
        return Err(SplineError::InvalidGrid("start and end must be finite"));
    }
    if end <= start {
        return Err(SplineError::InvalidGrid("end must be after start"));
    }
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(SplineError::InvalidGrid("rate must be positive and finite"));
    }
    let intervals = ((end - start) * rate_hz - 1e-9).ceil().max(1.0);
    if intervals > 1e8 {
        return Err(SplineError::InvalidGrid("more than 1e8 samples"));
    }
    let n = intervals as usize;
    let step = (end - start) / n as f64;
    Ok((0..=n)
        .map(|i| if i == n { end } else { start + step * i as f64 })
        .collect())
}

/// Values at points in ascending order, in linear time: a cursor walks the
/// knots `x` instead of one binary search (`interval`) per point. Unsorted
/// points still give correct values, only slower.
pub(crate) fn walk_sorted<T>(
    x: &[f64],
    xs: &[f64],
    interval: impl Fn(f64) -> usize,
    eval_in: impl Fn(usize, f64) -> T,
) -> Vec<T> {
    let last = x.len() - 2;
    let mut i = 0;
    xs.iter()
        .map(|&t| {
            if t < x[i] {
                i = interval(t);
            }
            while i < last && t >= x[i + 1] {
                i += 1;
            }
            eval_in(i, t)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
            .collect()
    }

    fn max_err(s: &CubicSpline, xs: &[f64], f: impl Fn(f64) -> SplinePoint) -> (f64, f64, f64) {
        xs.iter().fold((0.0_f64, 0.0_f64, 0.0_f64), |acc, &x| {
            let p = s.evaluate(x);
            let e = f(x);
            (
                acc.0.max((p.value - e.value).abs()),
                acc.1.max((p.first - e.first).abs()),
                acc.2.max((p.second - e.second).abs()),
            )
        })
    }

    fn sine(x: f64) -> SplinePoint {
        SplinePoint {
            value: x.sin(),
            first: x.cos(),
            second: -x.sin(),
        }
    }

    #[test]
    fn reproduces_straight_lines_exactly() {
        let x = [0.0, 0.3, 1.1, 1.2, 2.0, 3.5];
        let y: Vec<f64> = x.iter().map(|v| 2.0 - 0.7 * v).collect();
        let s = CubicSpline::natural(&x, &y).unwrap();
        for &v in &[-1.0, 0.0, 0.15, 1.15, 2.7, 3.5, 5.0] {
            let p = s.evaluate(v);
            assert!((p.value - (2.0 - 0.7 * v)).abs() < 1e-12);
            assert!((p.first + 0.7).abs() < 1e-12);
            assert!(p.second.abs() < 1e-12);
        }
        // Two knots give the chord.
        let s2 = CubicSpline::natural(&[1.0, 3.0], &[1.0, 5.0]).unwrap();
        assert!((s2.value(2.5) - 4.0).abs() < 1e-15);
    }

    #[test]
    fn interpolates_the_knots() {
        let x = [0.0, 0.5, 0.7, 2.0, 2.1, 4.0];
        let y = [1.0, -2.0, 0.5, 3.0, 3.0, -1.0];
        let s = CubicSpline::natural(&x, &y).unwrap();
        for (xi, yi) in x.iter().zip(&y) {
            assert!((s.value(*xi) - yi).abs() < 1e-12);
        }
        assert_eq!(s.moments()[0], 0.0);
        assert_eq!(s.moments()[5], 0.0);
        // Continuity of the first and second derivative across a knot.
        let (l, r) = (s.evaluate(2.0 - 1e-9), s.evaluate(2.0 + 1e-9));
        assert!((l.first - r.first).abs() < 1e-6);
        assert!((l.second - r.second).abs() < 1e-6);
    }

    /// sin on [0, 2π] has zero curvature at both ends, so the natural end
    /// condition is exact and the errors are those of the complete spline:
    /// |f−s| ≤ 5/384 h⁴, |f'−s'| ≤ h³/24, |f''−s''| ≤ 3/8 h² (Hall & Meyer
    /// 1976, with max|f⁗| = 1). Checked with a factor 1.5 of slack.
    #[test]
    fn sine_meets_the_classical_error_bounds_and_converges_at_fourth_order() {
        let fine = linspace(0.0, 2.0 * PI, 4001);
        let mut last: Option<f64> = None;
        for n in [9, 17, 33, 65] {
            let x = linspace(0.0, 2.0 * PI, n);
            let y: Vec<f64> = x.iter().map(|v| v.sin()).collect();
            let s = CubicSpline::natural(&x, &y).unwrap();
            let h = 2.0 * PI / (n - 1) as f64;
            let (e0, e1, e2) = max_err(&s, &fine, sine);
            assert!(e0 <= 1.5 * 5.0 / 384.0 * h.powi(4), "n={n} value {e0}");
            assert!(e1 <= 1.5 * h.powi(3) / 24.0, "n={n} slope {e1}");
            assert!(e2 <= 1.5 * 3.0 / 8.0 * h * h, "n={n} curvature {e2}");
            if let Some(prev) = last {
                let order = (prev / e0).log2();
                assert!(order > 3.8, "n={n} order {order}");
            }
            last = Some(e0);
        }
    }

    /// cos has curvature −1 at the ends, which the natural condition gets
    /// wrong: the slope error is O(h) at the end knots but decays into the
    /// interior, where the fourth-order accuracy returns.
    #[test]
    fn end_effects_of_the_natural_condition_stay_near_the_ends() {
        let n = 41;
        let x = linspace(0.0, 2.0 * PI, n);
        let y: Vec<f64> = x.iter().map(|v| v.cos()).collect();
        let s = CubicSpline::natural(&x, &y).unwrap();
        let h = 2.0 * PI / (n - 1) as f64;
        let end_err = (s.first_derivative(0.0) - 0.0).abs();
        assert!(end_err > 0.1 * h && end_err < 0.5 * h, "{end_err}");
        let interior = linspace(8.0 * h, 2.0 * PI - 8.0 * h, 1001);
        let (e0, e1, _) = max_err(&s, &interior, |v| SplinePoint {
            value: v.cos(),
            first: -v.sin(),
            second: -v.cos(),
        });
        assert!(e0 < 1e-5 && e1 < 1e-4, "{e0} {e1}");
    }

    #[test]
    fn not_a_knot_is_exact_for_cubics() {
        let x = [0.0, 0.4, 0.5, 1.3, 2.0, 2.2, 3.0];
        let f = |v: f64| 1.0 - 2.0 * v + 0.5 * v * v - 0.3 * v.powi(3);
        let y: Vec<f64> = x.iter().map(|&v| f(v)).collect();
        let s = CubicSpline::not_a_knot(&x, &y).unwrap();
        for v in linspace(0.0, 3.0, 61) {
            let p = s.evaluate(v);
            assert!((p.value - f(v)).abs() < 1e-12);
            assert!((p.first - (-2.0 + v - 0.9 * v * v)).abs() < 1e-11);
            assert!((p.second - (1.0 - 1.8 * v)).abs() < 1e-10);
        }
        // Four knots: the one cubic through them; three: the parabola.
        let s4 = CubicSpline::not_a_knot(&x[..4], &y[..4]).unwrap();
        assert!((s4.value(1.0) - f(1.0)).abs() < 1e-12);
        let q = |v: f64| 2.0 + v - 3.0 * v * v;
        let s3 = CubicSpline::not_a_knot(&[0.0, 0.3, 1.0], &[q(0.0), q(0.3), q(1.0)]).unwrap();
        assert!((s3.value(0.7) - q(0.7)).abs() < 1e-12);
        assert!((s3.second_derivative(0.1) + 6.0).abs() < 1e-12);
        // The natural spline is not exact on the same cubic.
        let n = CubicSpline::natural(&x, &y).unwrap();
        assert!((n.second_derivative(0.0) - 1.0).abs() > 0.5);
    }

    /// Where the natural condition is wrong (cos at 0), not-a-knot keeps the
    /// end accurate.
    #[test]
    fn not_a_knot_has_no_end_layer() {
        let n = 41;
        let x = linspace(0.0, 2.0 * PI, n);
        let y: Vec<f64> = x.iter().map(|v| v.cos()).collect();
        let nat = CubicSpline::natural(&x, &y).unwrap();
        let nak = CubicSpline::not_a_knot(&x, &y).unwrap();
        let h = 2.0 * PI / (n - 1) as f64;
        let all = linspace(0.0, 2.0 * PI, 2001);
        let cos = |v: f64| SplinePoint {
            value: v.cos(),
            first: -v.sin(),
            second: -v.cos(),
        };
        let (n0, n1, n2) = max_err(&nat, &all, cos);
        let (k0, k1, k2) = max_err(&nak, &all, cos);
        assert!(n2 > 0.9, "natural curvature error at the ends {n2}");
        assert!(
            k2 < 2.0 * h * h && k1 < h * h && k0 < h.powi(3),
            "{k0} {k1} {k2}"
        );
        assert!(k0 < n0 / 10.0 && k1 < n1 / 10.0);
    }

    #[test]
    fn non_uniform_knots_and_derivatives() {
        // Jittered knots, like video frame times with dropped frames.
        let x: Vec<f64> = (0..60)
            .map(|i| i as f64 * 0.1 + 0.03 * ((i * 7 % 5) as f64 - 2.0) / 2.0)
            .collect();
        let y: Vec<f64> = x.iter().map(|v| (1.3 * v).sin()).collect();
        let s = CubicSpline::natural(&x, &y).unwrap();
        let interior = linspace(1.0, 5.0, 500);
        let (e0, e1, e2) = max_err(&s, &interior, |v| SplinePoint {
            value: (1.3 * v).sin(),
            first: 1.3 * (1.3 * v).cos(),
            second: -1.69 * (1.3 * v).sin(),
        });
        // The same classical bounds with the largest spacing; max|f⁗| = 1.3⁴.
        let h = x.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
        let d4 = 1.3f64.powi(4);
        assert!(e0 <= 5.0 / 384.0 * h.powi(4) * d4, "{e0}");
        assert!(e1 <= h.powi(3) / 24.0 * d4, "{e1}");
        assert!(e2 <= 3.0 / 8.0 * h * h * d4, "{e2}");
    }

    #[test]
    fn sorted_evaluation_and_resampling_match_pointwise() {
        let x = linspace(0.0, 3.0, 13);
        let y: Vec<f64> = x.iter().map(|v| v.exp()).collect();
        let s = CubicSpline::natural(&x, &y).unwrap();
        let xs = linspace(-0.5, 3.5, 97);
        for (p, &v) in s.evaluate_sorted(&xs).iter().zip(&xs) {
            assert_eq!(*p, s.evaluate(v));
        }
        let r = resample(&x, &y, &xs).unwrap();
        for (rv, &v) in r.iter().zip(&xs) {
            assert_eq!(*rv, s.value(v));
        }
        // Unsorted input is still right.
        let back: Vec<f64> = xs.iter().rev().copied().collect();
        for (p, &v) in s.evaluate_sorted(&back).iter().zip(&back) {
            assert_eq!(*p, s.evaluate(v));
        }
    }

    #[test]
    fn integral_is_exact_for_the_piecewise_cubic() {
        let x = linspace(0.0, PI, 33);
        let y: Vec<f64> = x.iter().map(|v| v.sin()).collect();
        let s = CubicSpline::natural(&x, &y).unwrap();
        assert!((s.integral(0.0, PI) - 2.0).abs() < 1e-5);
        assert!((s.integral(0.3, 1.9) - (0.3f64.cos() - 1.9f64.cos())).abs() < 1e-6);
        // Against a fine trapezoid of the spline itself, including the
        // straight continuations.
        let xs = linspace(-0.4, PI + 0.4, 20001);
        let mut trap = 0.0;
        for w in xs.windows(2) {
            trap += (w[1] - w[0]) * (s.value(w[0]) + s.value(w[1])) / 2.0;
        }
        assert!((s.integral(-0.4, PI + 0.4) - trap).abs() < 1e-7);
    }

    #[test]
    fn uniform_grid_ends_exactly_on_end() {
        let g = uniform_grid(0.1, 3.7, 500.0).unwrap();
        assert_eq!(g.len(), 1801);
        assert_eq!(*g.last().unwrap(), 3.7);
        assert!((g[1] - g[0] - 0.002).abs() < 1e-12);
        let g = uniform_grid(0.0, 1.0, 3.5).unwrap();
        assert_eq!(g.len(), 5);
        assert!(g.windows(2).all(|w| w[1] - w[0] <= 1.0 / 3.5));
        assert!(uniform_grid(1.0, 1.0, 10.0).is_err());
        assert!(uniform_grid(0.0, 1.0, 0.0).is_err());
        assert!(uniform_grid(0.0, f64::NAN, 10.0).is_err());
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        assert_eq!(
            CubicSpline::natural(&[1.0], &[1.0]),
            Err(SplineError::TooFewKnots(1))
        );
        assert_eq!(
            CubicSpline::natural(&[1.0, 2.0], &[1.0]),
            Err(SplineError::LengthMismatch { x: 2, y: 1 })
        );
        assert_eq!(
            CubicSpline::natural(&[0.0, 1.0, 2.0], &[1.0, f64::NAN, 0.0]),
            Err(SplineError::NonFinite { index: 1 })
        );
        assert_eq!(
            CubicSpline::natural(&[0.0, 1.0, 1.0], &[1.0, 2.0, 0.0]),
            Err(SplineError::NotIncreasing { index: 2 })
        );
        assert!(resample(&[], &[], &[0.0]).is_err());
    }
}
