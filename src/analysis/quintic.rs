//! Quintic interpolating splines (C⁴), for accelerations read off video
//! frames.
//!
//! The inverse dynamics and Lighthill's reactive force both need the second
//! time derivative of points sampled at the camera's rate. A cubic spline's
//! second derivative is piecewise linear and second-order accurate: at
//! 50 fps a kick's third harmonic (≈ 7 Hz, ωh ≈ 0.9) loses several per cent
//! of its acceleration, which shows up as joint-torque errors of 1–2 % of
//! peak against a simulated swimmer whose torques are known. The quintic
//! spline's second derivative is fourth-order accurate (about 40× smaller
//! error there, see the tests).
//!
//! Form: on each interval a quintic Hermite piece fixed by the value, first
//! and second derivative at both knots; the knot derivatives are the
//! unknowns, and continuity of the third and fourth derivatives at the
//! interior knots gives a block-tridiagonal system (2×2 blocks). At the two
//! end knots the first and second derivatives are those of the quintic
//! through the six end knots, so any quintic polynomial is reproduced
//! exactly and there is no end layer of the "natural" kind. Fewer than six
//! knots give the not-a-knot cubic.
//!
//! Outside the knot range the spline continues as the straight line
//! through the end knot with the end slope, as [`CubicSpline`] does.

use super::spline::{CubicSpline, EndCondition, SplineError, SplinePoint};

/// Which interpolant goes through frames in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SplineKind {
    /// Cubic, zero second derivative at the ends.
    CubicNatural,
    /// Cubic, not-a-knot ends (Matlab's `spline`).
    CubicNotAKnot,
    /// Quintic, C⁴, exact for quintics (see the module docs).
    #[default]
    Quintic,
}

/// A cubic or a quintic interpolating spline, behind one interface.
#[derive(Debug, Clone, PartialEq)]
pub enum Interpolant {
    Cubic(CubicSpline),
    Quintic(QuinticSpline),
}

impl Interpolant {
    pub fn new(x: &[f64], y: &[f64], kind: SplineKind) -> Result<Self, SplineError> {
        Ok(match kind {
            SplineKind::CubicNatural => Self::Cubic(CubicSpline::new(x, y, EndCondition::Natural)?),
            SplineKind::CubicNotAKnot => {
                Self::Cubic(CubicSpline::new(x, y, EndCondition::NotAKnot)?)
            }
            SplineKind::Quintic if x.len() < 6 => {
                Self::Cubic(CubicSpline::new(x, y, EndCondition::NotAKnot)?)
            }
            SplineKind::Quintic => Self::Quintic(QuinticSpline::new(x, y)?),
        })
    }

    pub fn evaluate(&self, x: f64) -> SplinePoint {
        match self {
            Self::Cubic(s) => s.evaluate(x),
            Self::Quintic(s) => s.evaluate(x),
        }
    }

    pub fn value(&self, x: f64) -> f64 {
        self.evaluate(x).value
    }

    pub fn first_derivative(&self, x: f64) -> f64 {
        self.evaluate(x).first
    }

    pub fn evaluate_sorted(&self, xs: &[f64]) -> Vec<SplinePoint> {
        match self {
            Self::Cubic(s) => s.evaluate_sorted(xs),
            Self::Quintic(s) => s.evaluate_sorted(xs),
        }
    }
}

/// A C⁴ quintic spline through `(x[i], y[i])`, stored as knot values, first
/// and second derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct QuinticSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    d: Vec<f64>,
    c: Vec<f64>,
}

type Block = [[f64; 2]; 2];

fn mul(a: &Block, b: &Block) -> Block {
    [
        [
            a[0][0] * b[0][0] + a[0][1] * b[1][0],
            a[0][0] * b[0][1] + a[0][1] * b[1][1],
        ],
        [
            a[1][0] * b[0][0] + a[1][1] * b[1][0],
            a[1][0] * b[0][1] + a[1][1] * b[1][1],
        ],
    ]
}

fn mulv(a: &Block, v: [f64; 2]) -> [f64; 2] {
    [
        a[0][0] * v[0] + a[0][1] * v[1],
        a[1][0] * v[0] + a[1][1] * v[1],
    ]
}

fn inv(a: &Block) -> Option<Block> {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let scale = a.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if det.is_nan() || det.abs() <= 1e-14 * scale * scale {
        return None;
    }
    Some([
        [a[1][1] / det, -a[0][1] / det],
        [-a[1][0] / det, a[0][0] / det],
    ])
}

/// First and second derivative at `x[at]` of the quintic through the six
/// knots `idx` (Vandermonde in scaled, shifted coordinates, partial pivoting).
fn end_derivatives(x: &[f64], y: &[f64], idx: std::ops::Range<usize>, at: usize) -> [f64; 2] {
    let scale = (x[idx.end - 1] - x[idx.start]).max(f64::MIN_POSITIVE);
    let mut a = [[0.0; 7]; 6];
    for (r, i) in idx.enumerate() {
        let u = (x[i] - x[at]) / scale;
        let mut p = 1.0;
        for c in 0..6 {
            a[r][c] = p;
            p *= u;
        }
        a[r][6] = y[i];
    }
    for col in 0..6 {
        let piv = (col..6)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        a.swap(col, piv);
        for r in col + 1..6 {
            let f = a[r][col] / a[col][col];
            for c in col..7 {
                a[r][c] -= f * a[col][c];
            }
        }
    }
    let mut coef = [0.0; 6];
    for r in (0..6).rev() {
        let s: f64 = (r + 1..6).map(|c| a[r][c] * coef[c]).sum();
        coef[r] = (a[r][6] - s) / a[r][r];
    }
    [coef[1] / scale, 2.0 * coef[2] / (scale * scale)]
}

impl QuinticSpline {
    /// Builds the spline; at least six knots, finite and strictly increasing.
    pub fn new(x: &[f64], y: &[f64]) -> Result<Self, SplineError> {
        super::spline::check_knots(x, y, 6)?;
        let n = x.len();
        let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        // Unknowns scaled by the mean step (D = d·s, C = c·s²) and rows by
        // s³ and s⁴, so the blocks are O(1) whatever the units of time.
        let s = (x[n - 1] - x[0]) / (n - 1) as f64;
        let mut d = vec![0.0; n];
        let mut c = vec![0.0; n];
        [d[0], c[0]] = end_derivatives(x, y, 0..6, 0);
        [d[n - 1], c[n - 1]] = end_derivatives(x, y, n - 6..n, n - 1);
        let m = n - 2;
        let mut lower = vec![[[0.0; 2]; 2]; m];
        let mut diag = vec![[[0.0; 2]; 2]; m];
        let mut upper = vec![[[0.0; 2]; 2]; m];
        let mut rhs = vec![[0.0; 2]; m];
        for k in 0..m {
            let i = k + 1;
            let (l, r) = (h[i - 1] / s, h[i] / s);
            let (dl, dr) = (y[i] - y[i - 1], y[i + 1] - y[i]);
            // Third-derivative continuity (row 0), fourth (row 1); columns
            // (D, C) of knots i − 1, i, i + 1.
            lower[k] = [
                [-24.0 / (l * l), -3.0 / l],
                [-168.0 / l.powi(3), -24.0 / (l * l)],
            ];
            diag[k] = [
                [-36.0 / (l * l) + 36.0 / (r * r), 9.0 / l + 9.0 / r],
                [
                    -192.0 / l.powi(3) - 192.0 / r.powi(3),
                    36.0 / (l * l) - 36.0 / (r * r),
                ],
            ];
            upper[k] = [
                [24.0 / (r * r), -3.0 / r],
                [-168.0 / r.powi(3), 24.0 / (r * r)],
            ];
            rhs[k] = [
                60.0 * dr / r.powi(3) - 60.0 * dl / l.powi(3),
                -360.0 * dl / l.powi(4) - 360.0 * dr / r.powi(4),
            ];
        }
        // Known end knots move to the right-hand side.
        let first = [d[0] * s, c[0] * s * s];
        let last = [d[n - 1] * s, c[n - 1] * s * s];
        let lf = mulv(&lower[0], first);
        rhs[0] = [rhs[0][0] - lf[0], rhs[0][1] - lf[1]];
        let ul = mulv(&upper[m - 1], last);
        rhs[m - 1] = [rhs[m - 1][0] - ul[0], rhs[m - 1][1] - ul[1]];
        // Block Thomas algorithm.
        let singular = || SplineError::InvalidGrid("quintic spline system is singular");
        for k in 1..m {
            let f = mul(&lower[k], &inv(&diag[k - 1]).ok_or_else(singular)?);
            let fu = mul(&f, &upper[k - 1]);
            for a in 0..2 {
                for b in 0..2 {
                    diag[k][a][b] -= fu[a][b];
                }
            }
            let fr = mulv(&f, rhs[k - 1]);
            rhs[k] = [rhs[k][0] - fr[0], rhs[k][1] - fr[1]];
        }
        let mut u = vec![[0.0; 2]; m];
        u[m - 1] = mulv(&inv(&diag[m - 1]).ok_or_else(singular)?, rhs[m - 1]);
        for k in (0..m - 1).rev() {
            let cu = mulv(&upper[k], u[k + 1]);
            u[k] = mulv(
                &inv(&diag[k]).ok_or_else(singular)?,
                [rhs[k][0] - cu[0], rhs[k][1] - cu[1]],
            );
        }
        for k in 0..m {
            d[k + 1] = u[k][0] / s;
            c[k + 1] = u[k][1] / (s * s);
        }
        if d.iter().chain(&c).any(|v| !v.is_finite()) {
            return Err(singular());
        }
        Ok(Self {
            x: x.to_vec(),
            y: y.to_vec(),
            d,
            c,
        })
    }

    fn interval(&self, x: f64) -> usize {
        let idx = self.x.partition_point(|&k| k <= x);
        idx.saturating_sub(1).min(self.x.len() - 2)
    }

    fn eval_in(&self, i: usize, x: f64) -> SplinePoint {
        let n = self.x.len();
        if x < self.x[0] || x > self.x[n - 1] {
            let e = if x < self.x[0] { 0 } else { n - 1 };
            return SplinePoint {
                value: self.y[e] + self.d[e] * (x - self.x[e]),
                first: self.d[e],
                second: 0.0,
            };
        }
        let h = self.x[i + 1] - self.x[i];
        let (y0, y1) = (self.y[i], self.y[i + 1]);
        let (d0, d1) = (self.d[i] * h, self.d[i + 1] * h);
        let (c0, c1) = (self.c[i] * h * h, self.c[i + 1] * h * h);
        let a = [
            y0,
            d0,
            c0 / 2.0,
            -1.5 * c0 + 0.5 * c1 - 6.0 * d0 - 4.0 * d1 - 10.0 * y0 + 10.0 * y1,
            1.5 * c0 - c1 + 8.0 * d0 + 7.0 * d1 + 15.0 * y0 - 15.0 * y1,
            -0.5 * c0 + 0.5 * c1 - 3.0 * d0 - 3.0 * d1 - 6.0 * y0 + 6.0 * y1,
        ];
        let t = (x - self.x[i]) / h;
        let value = a[0] + t * (a[1] + t * (a[2] + t * (a[3] + t * (a[4] + t * a[5]))));
        let first = a[1] + t * (2.0 * a[2] + t * (3.0 * a[3] + t * (4.0 * a[4] + t * 5.0 * a[5])));
        let second = 2.0 * a[2] + t * (6.0 * a[3] + t * (12.0 * a[4] + t * 20.0 * a[5]));
        SplinePoint {
            value,
            first: first / h,
            second: second / (h * h),
        }
    }

    pub fn evaluate(&self, x: f64) -> SplinePoint {
        self.eval_in(self.interval(x), x)
    }

    pub fn value(&self, x: f64) -> f64 {
        self.evaluate(x).value
    }

    /// Evaluates at points in ascending order in linear time.
    pub fn evaluate_sorted(&self, xs: &[f64]) -> Vec<SplinePoint> {
        super::spline::walk_sorted(&self.x, xs, |x| self.interval(x), |i, x| self.eval_in(i, x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Knots at a camera's rate with timestamp jitter (deterministic).
    fn jittered(fps: f64, span_s: f64) -> Vec<f64> {
        let n = (span_s * fps) as usize;
        (0..n)
            .map(|i| i as f64 / fps + 4e-4 * ((i as f64 * 12.9898).sin() * 43758.5453).fract())
            .collect()
    }

    /// Any quintic is reproduced exactly (the end derivatives are exact for
    /// it and the interpolant is unique): value and derivatives to round-off.
    #[test]
    fn reproduces_quintics() {
        let x = jittered(50.0, 1.0);
        let p = |t: f64| {
            0.3 - 1.2 * t + 0.7 * t * t + 2.0 * t.powi(3) - 1.5 * t.powi(4) + 0.4 * t.powi(5)
        };
        let p2 = |t: f64| 1.4 + 12.0 * t - 18.0 * t * t + 8.0 * t.powi(3);
        let y: Vec<f64> = x.iter().map(|&t| p(t)).collect();
        let s = QuinticSpline::new(&x, &y).unwrap();
        for k in 0..200 {
            let t = (x[0] + (x[x.len() - 1] - x[0]) * k as f64 / 199.0).min(x[x.len() - 1]);
            let e = s.evaluate(t);
            assert!((e.value - p(t)).abs() < 1e-10, "{t}");
            assert!(
                (e.second - p2(t)).abs() < 1e-6,
                "{t}: {} vs {}",
                e.second,
                p2(t)
            );
        }
    }

    /// A kick-like signal (2.3 Hz and its third harmonic) at 50 fps: the
    /// quintic's acceleration error away from the ends is a small fraction
    /// of the not-a-knot cubic's (measured: 0.07 % against 3 % of the RMS
    /// acceleration); both converge as h⁴ and h² when the rate doubles.
    #[test]
    fn acceleration_is_fourth_order_and_beats_the_cubic() {
        let w = 2.0 * PI * 2.3;
        let f = |t: f64| (w * t).sin() + 0.3 * (3.0 * w * t + 1.0).sin();
        let f2 = |t: f64| -w * w * (w * t).sin() - 2.7 * w * w * (3.0 * w * t + 1.0).sin();
        let rms = |fps: f64, quintic: bool| -> (f64, f64) {
            let x = jittered(fps, 3.0);
            let y: Vec<f64> = x.iter().map(|&t| f(t)).collect();
            let kind = if quintic {
                SplineKind::Quintic
            } else {
                SplineKind::CubicNotAKnot
            };
            let s = Interpolant::new(&x, &y, kind).unwrap();
            let (mut se, mut sr) = (0.0, 0.0);
            for k in 0..2000 {
                let t = 0.5 + 2.0 * k as f64 / 1999.0;
                se += (s.evaluate(t).second - f2(t)).powi(2);
                sr += f2(t).powi(2);
            }
            ((se / sr).sqrt(), 0.0)
        };
        let (q50, _) = rms(50.0, true);
        let (c50, _) = rms(50.0, false);
        let (q100, _) = rms(100.0, true);
        let (c100, _) = rms(100.0, false);
        println!(
            "relative RMS acceleration error: quintic {q50:.2e} (50 fps), {q100:.2e} (100 fps); cubic {c50:.2e}, {c100:.2e}"
        );
        assert!(q50 < 0.05 * c50, "{q50} vs {c50}");
        // Order: a doubled rate divides the error by about 16 (quintic) and
        // 4 (cubic); jitter makes it inexact, hence the margins.
        assert!(q50 / q100 > 10.0, "{}", q50 / q100);
        assert!(c50 / c100 > 3.0, "{}", c50 / c100);
    }

    #[test]
    fn continues_straight_beyond_the_ends_and_refuses_bad_knots() {
        let x: Vec<f64> = (0..8).map(|i| i as f64 * 0.1).collect();
        let y: Vec<f64> = x.iter().map(|t| t * t).collect();
        let s = QuinticSpline::new(&x, &y).unwrap();
        let e = s.evaluate(-0.1);
        assert!((e.value - 0.0).abs() < 1e-12 && e.second == 0.0);
        let e = s.evaluate(0.8);
        assert!((e.value - (0.49 + 1.4 * 0.1)).abs() < 1e-9);
        assert!(QuinticSpline::new(&x[..5], &y[..5]).is_err());
        assert!(Interpolant::new(&x[..5], &y[..5], SplineKind::Quintic).is_ok());
        let mut bad = y.clone();
        bad[3] = f64::NAN;
        assert!(QuinticSpline::new(&x, &bad).is_err());
        let mut xb = x.clone();
        xb[4] = xb[3];
        assert!(QuinticSpline::new(&xb, &y).is_err());
    }
}
