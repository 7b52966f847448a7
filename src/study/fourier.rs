//! A run's joint angles as Fourier series of its kick frequency (thesis
//! ch. 5 and §7.3): per joint a mean and `a_h cos(hωτ) + b_h sin(hωτ)` for
//! `h = 1..H`, `τ` the time from the first solved frame, fitted by least
//! squares to the base solve's smoothed angles over its whole kicks, with
//! the goodness of fit of each joint (R², RMS) as in Table 7.1.
//!
//! The thesis cut its ten kicks into cycles, averaged them on normalised
//! time and fitted five terms to the mean cycle. A least-squares fit of the
//! same harmonics over whole kicks at the kick frequency is that fit: over
//! whole periods the harmonics are orthogonal, so the coefficients are the
//! ensemble-mean cycle's Fourier coefficients, and what the series cannot
//! hold (inter-kick variation, drift, higher harmonics) is what the R² and
//! RMS report — the thesis's reason for its Table 7.1 values.
//!
//! Besides the joints the hip's vertical path (the body's heave, metres)
//! is fitted the same way, so a study can scale the whole body's motion:
//! the points are rebuilt from the hip path and the angles (§4.4), and a
//! heave kept at the base's amplitude would leave a rigid heaving body
//! producing thrust of its own when every joint amplitude is zero.

use super::{BaseRun, StudyError};
use crate::body::{Joint, JointAngles, Landmark};
use crate::model::kinematics::JointSeries;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The name of the hip's vertical path among the coefficient names.
pub const HEAVE: &str = "heave";

/// `mean + Σ_h a_h cos(hωτ) + b_h sin(hωτ)`; degrees for a joint, metres
/// for the heave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct FourierSeries {
    pub mean: f64,
    /// Cosine coefficients `a_1..a_H`.
    pub a: Vec<f64>,
    /// Sine coefficients `b_1..b_H`.
    pub b: Vec<f64>,
}

impl FourierSeries {
    /// The value at `tau_s` (time from the series' origin) for `omega`
    /// (rad/s).
    pub fn value(&self, omega: f64, tau_s: f64) -> f64 {
        let mut v = self.mean;
        for (h, (a, b)) in self.a.iter().zip(&self.b).enumerate() {
            let x = (h + 1) as f64 * omega * tau_s;
            v += a * x.cos() + b * x.sin();
        }
        v
    }

    /// Amplitude of harmonic `h` (1-based): `√(a² + b²)`.
    pub fn amplitude(&self, h: usize) -> f64 {
        match (self.a.get(h - 1), self.b.get(h - 1)) {
            (Some(a), Some(b)) => a.hypot(*b),
            _ => 0.0,
        }
    }

    /// Phase of harmonic `h` in `A cos(hωτ − φ)` form, radians.
    pub fn phase_rad(&self, h: usize) -> f64 {
        match (self.a.get(h - 1), self.b.get(h - 1)) {
            (Some(a), Some(b)) => b.atan2(*a),
            _ => 0.0,
        }
    }

    fn scale_oscillation(&mut self, k: f64) {
        for x in self.a.iter_mut().chain(self.b.iter_mut()) {
            *x *= k;
        }
    }
}

/// How well one series holds the data it was fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct FitQuality {
    /// `1 − SS_res / SS_tot` over the fitted frames.
    pub r_squared: f64,
    /// Root-mean-square residual: degrees for a joint, metres for the heave.
    pub rms: f64,
    /// Standard deviation of the data (what R² compares the residual with).
    pub sd: f64,
}

/// One run's kinematics as Fourier series of its kick frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FourierKinematics {
    pub frequency_hz: f64,
    pub harmonics: usize,
    /// The time origin of `τ`: the first fitted (solved) frame, s.
    pub t0_s: f64,
    /// The fitted span (first and last solved frame), s.
    pub span_s: [f64; 2],
    /// Per joint in [`Joint::ALL`] order, degrees.
    pub joints: Vec<(Joint, FourierSeries)>,
    /// The hip's vertical position, metres.
    pub heave: FourierSeries,
    /// Goodness of fit per joint name and [`HEAVE`], in that order.
    pub quality: Vec<(String, FitQuality)>,
}

/// Least-squares coefficients of `mean + Σ a_h cos + b_h sin` and the fit's
/// quality (QR of the design matrix: no normal equations to square the
/// conditioning).
fn fit_series(
    tau_s: &[f64],
    y: &[f64],
    omega: f64,
    harmonics: usize,
) -> Option<(FourierSeries, FitQuality)> {
    let n = y.len();
    let m = 1 + 2 * harmonics;
    if n <= m {
        return None;
    }
    let basis = |i: usize, j: usize| -> f64 {
        if j == 0 {
            return 1.0;
        }
        let h = j.div_ceil(2) as f64;
        let x = h * omega * tau_s[i];
        if j % 2 == 1 { x.cos() } else { x.sin() }
    };
    let a = nalgebra::DMatrix::from_fn(n, m, basis);
    let rhs = nalgebra::DVector::from_column_slice(y);
    let svd = a.clone().svd(true, true);
    // A rank-deficient design (too short a span for the harmonics) is
    // refused rather than solved with made-up coefficients.
    let smax = svd.singular_values.max();
    if svd.singular_values.min() <= 1e-9 * smax {
        return None;
    }
    let c = svd.solve(&rhs, 1e-12).ok()?;
    let fitted = &a * &c;
    let mean_y = y.iter().sum::<f64>() / n as f64;
    let ss_tot: f64 = y.iter().map(|v| (v - mean_y).powi(2)).sum();
    let ss_res: f64 = y
        .iter()
        .zip(fitted.iter())
        .map(|(v, f)| (v - f).powi(2))
        .sum();
    let q = FitQuality {
        // A constant series is held exactly by its mean.
        r_squared: if ss_tot > 0.0 {
            1.0 - ss_res / ss_tot
        } else {
            1.0
        },
        rms: (ss_res / n as f64).sqrt(),
        sd: (ss_tot / n as f64).sqrt(),
    };
    let s = FourierSeries {
        mean: c[0],
        a: (0..harmonics).map(|h| c[1 + 2 * h]).collect(),
        b: (0..harmonics).map(|h| c[2 + 2 * h]).collect(),
    };
    Some((s, q))
}

impl FourierKinematics {
    /// The series of `harmonics` terms fitted to the base solve's smoothed
    /// joint angles and hip height over its solved frames (whole kicks), at
    /// its kick frequency.
    pub fn fit(base: &BaseRun, harmonics: usize) -> Result<Self, StudyError> {
        let out = &base.output;
        if harmonics == 0 {
            return Err(StudyError::Settings(
                "the Fourier representation needs at least one harmonic".into(),
            ));
        }
        let frequency_hz = out
            .kick_frequency_hz
            .filter(|f| f.is_finite() && *f > 0.0)
            .ok_or_else(|| {
                StudyError::Settings(
                    "the base run has no kick frequency (fewer than two whole kicks): no Fourier series to fit".into(),
                )
            })?;
        let r = out.frames_solved.clone();
        if r.end > out.angles.t_s.len() || r.end > out.rebuilt.len() || r.is_empty() {
            return Err(StudyError::Settings(
                "the base run's solved frames are outside its angles".into(),
            ));
        }
        let t = &out.angles.t_s[r.clone()];
        let t0_s = t[0];
        let tau: Vec<f64> = t.iter().map(|x| x - t0_s).collect();
        let omega = 2.0 * PI * frequency_hz;
        let too_short = || {
            StudyError::Settings(format!(
                "{} solved frames over {:.2} s cannot hold {harmonics} harmonics of {frequency_hz:.2} Hz",
                tau.len(),
                tau.last().copied().unwrap_or(0.0)
            ))
        };
        let mut joints = Vec::new();
        let mut quality = Vec::new();
        for j in Joint::ALL {
            let y: Vec<f64> = out.angles.angles[r.clone()]
                .iter()
                .map(|a| a.get(j).to_degrees())
                .collect();
            let (s, q) = fit_series(&tau, &y, omega, harmonics).ok_or_else(too_short)?;
            joints.push((j, s));
            quality.push((j.name().to_string(), q));
        }
        let hz: Vec<f64> = out.rebuilt[r.clone()]
            .iter()
            .map(|p| p[Landmark::Hip.index()][1])
            .collect();
        let (heave, q) = fit_series(&tau, &hz, omega, harmonics).ok_or_else(too_short)?;
        quality.push((HEAVE.to_string(), q));
        Ok(Self {
            frequency_hz,
            harmonics,
            t0_s,
            span_s: [t0_s, t[t.len() - 1]],
            joints,
            heave,
            quality,
        })
    }

    fn omega(&self) -> f64 {
        2.0 * PI * self.frequency_hz
    }

    /// The series of a joint.
    pub fn joint(&self, j: Joint) -> &FourierSeries {
        &self
            .joints
            .iter()
            .find(|(x, _)| *x == j)
            .expect("every joint is fitted")
            .1
    }

    /// The goodness of fit of a joint name or [`HEAVE`].
    pub fn quality_of(&self, name: &str) -> Option<FitQuality> {
        self.quality
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, q)| *q)
    }

    /// A copy with the harmonic coefficients (not the means) of `joints`
    /// times `k`; the heave is left as it is ([`Self::with_heave_scaled`]).
    pub fn scaled(&self, k: f64, joints: &[Joint]) -> Self {
        let mut out = self.clone();
        for (j, s) in &mut out.joints {
            if joints.contains(j) {
                s.scale_oscillation(k);
            }
        }
        out
    }

    /// A copy with the heave's oscillation times `k` (its mean height kept).
    pub fn with_heave_scaled(&self, k: f64) -> Self {
        let mut out = self.clone();
        out.heave.scale_oscillation(k);
        out
    }

    /// Joint angles (radians) at the given times.
    pub fn joint_series(&self, t_s: &[f64]) -> JointSeries {
        let w = self.omega();
        let angles = t_s
            .iter()
            .map(|&t| {
                let mut a = JointAngles::default();
                for (j, s) in &self.joints {
                    a.set(*j, s.value(w, t - self.t0_s).to_radians());
                }
                a
            })
            .collect();
        JointSeries {
            t_s: t_s.to_vec(),
            angles,
        }
    }

    /// The same as [`Self::joint_series`] (the name the studies use).
    pub fn evaluate(&self, t_s: &[f64]) -> JointSeries {
        self.joint_series(t_s)
    }

    /// The hip's height (m) at `t_s`.
    pub fn hip_z_m(&self, t_s: f64) -> f64 {
        self.heave.value(self.omega(), t_s - self.t0_s)
    }

    /// Every coefficient's name: `hip.mean`, `hip.a1`, `hip.b1`, …,
    /// `heave.a1`, … in joint order.
    pub fn coefficient_names(&self) -> Vec<String> {
        let mut v = Vec::new();
        let names = Joint::ALL
            .iter()
            .map(|j| j.name())
            .chain(std::iter::once(HEAVE));
        for n in names {
            v.push(format!("{n}.mean"));
            for h in 1..=self.harmonics {
                v.push(format!("{n}.a{h}"));
                v.push(format!("{n}.b{h}"));
            }
        }
        v
    }

    fn slot(&mut self, name: &str) -> Result<&mut f64, StudyError> {
        let harmonics = self.harmonics;
        let bad = || {
            StudyError::Settings(format!(
                "unknown Fourier coefficient '{name}' (e.g. hip.mean, knee.a1, ankle.b2, heave.a1; joints {}, harmonics 1..{harmonics})",
                Joint::ALL.map(|j| j.name()).join(", "),
            ))
        };
        let (series, coef) = name.split_once('.').ok_or_else(bad)?;
        let s = if series == HEAVE {
            &mut self.heave
        } else {
            match self.joints.iter_mut().find(|(j, _)| j.name() == series) {
                Some((_, s)) => s,
                None => return Err(bad()),
            }
        };
        if coef == "mean" {
            return Ok(&mut s.mean);
        }
        let mut chars = coef.chars();
        let kind = chars.next();
        let h: usize = chars.as_str().parse().map_err(|_| bad())?;
        if h == 0 || h > harmonics {
            return Err(bad());
        }
        match kind {
            Some('a') => Ok(&mut s.a[h - 1]),
            Some('b') => Ok(&mut s.b[h - 1]),
            _ => Err(bad()),
        }
    }

    /// A coefficient by name (degrees for a joint, metres for the heave).
    pub fn get(&self, name: &str) -> Result<f64, StudyError> {
        let mut c = self.clone();
        c.slot(name).map(|x| *x)
    }

    /// Sets a coefficient by name.
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), StudyError> {
        *self.slot(name)? = value;
        Ok(())
    }

    /// The goodness-of-fit table in the form of thesis Table 7.1: one row
    /// of R² and one of RMS error, a column per joint (and the heave).
    pub fn quality_table_md(&self) -> String {
        let mut s = String::from("| | ");
        s.push_str(
            &self
                .quality
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(" | "),
        );
        s.push_str(" |\n|---|");
        s.push_str(&"---:|".repeat(self.quality.len()));
        s.push_str(&format!("\n| R² ({} harmonics) | ", self.harmonics));
        s.push_str(
            &self
                .quality
                .iter()
                .map(|(_, q)| format!("{:.4}", q.r_squared))
                .collect::<Vec<_>>()
                .join(" | "),
        );
        s.push_str(" |\n| RMS error (° ; heave mm) | ");
        s.push_str(
            &self
                .quality
                .iter()
                .map(|(n, q)| {
                    if n == HEAVE {
                        format!("{:.2}", 1e3 * q.rms)
                    } else {
                        format!("{:.3}", q.rms)
                    }
                })
                .collect::<Vec<_>>()
                .join(" | "),
        );
        s.push_str(" |\n");
        s
    }
}
