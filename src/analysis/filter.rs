//! Zero-lag Butterworth low-pass filtering (filtfilt).
//!
//! A second-order Butterworth run forward and back has its −3 dB point below
//! the design cutoff. Following Robertson & Dowling (2003) and Winter (4th
//! ed., p. 69) the cutoff is corrected in the prewarped domain:
//! `w_c = tan(π f_c / f_s) / C`, `C = (2^(1/n) − 1)^(1/4)` with n = 2 passes,
//! so the double pass has −3 dB exactly at `f_c`.

use std::f64::consts::{PI, SQRT_2};

/// Transposed direct-form II biquad coefficients (a0 = 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 3],
}

/// The double-pass correction factor for a second-order filter.
pub fn double_pass_correction() -> f64 {
    (2f64.powf(0.5) - 1.0).powf(0.25)
}

impl Biquad {
    /// Second-order Butterworth low-pass whose *double pass* has −3 dB at
    /// `cutoff_hz`.
    pub fn butterworth_lowpass_filtfilt(
        cutoff_hz: f64,
        sample_rate_hz: f64,
    ) -> Result<Self, String> {
        check_rates(cutoff_hz, sample_rate_hz)?;
        let warped = (PI * cutoff_hz / sample_rate_hz).tan() / double_pass_correction();
        if !(warped.is_finite() && warped > 0.0) || cutoff_hz >= 0.45 * sample_rate_hz {
            return Err(format!(
                "cutoff {cutoff_hz} Hz is too close to the Nyquist frequency of {sample_rate_hz} Hz sampling"
            ));
        }
        Ok(Self::from_prewarped(warped))
    }

    /// Plain second-order Butterworth with the analog cutoff `k = tan(π fc/fs)`.
    pub fn from_prewarped(k: f64) -> Self {
        let k2 = k * k;
        let norm = 1.0 / (1.0 + SQRT_2 * k + k2);
        let b0 = k2 * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [1.0, 2.0 * (k2 - 1.0) * norm, (1.0 - SQRT_2 * k + k2) * norm],
        }
    }

    /// Second-order low-pass section of quality factor `q` with the analog
    /// cutoff `k = tan(π fc/fs)` (bilinear transform); `q = 1/√2` is
    /// [`Self::from_prewarped`].
    pub fn from_prewarped_q(k: f64, q: f64) -> Self {
        let k2 = k * k;
        let norm = 1.0 / (1.0 + k / q + k2);
        let b0 = k2 * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [1.0, 2.0 * (k2 - 1.0) * norm, (1.0 - k / q + k2) * norm],
        }
    }

    /// |H(e^{jω})| of one pass at `f_hz`.
    pub fn magnitude(&self, f_hz: f64, sample_rate_hz: f64) -> f64 {
        let w = 2.0 * PI * f_hz / sample_rate_hz;
        let (c1, s1, c2, s2) = (w.cos(), w.sin(), (2.0 * w).cos(), (2.0 * w).sin());
        let num = ((self.b[0] + self.b[1] * c1 + self.b[2] * c2).powi(2)
            + (self.b[1] * s1 + self.b[2] * s2).powi(2))
        .sqrt();
        let den = ((1.0 + self.a[1] * c1 + self.a[2] * c2).powi(2)
            + (self.a[1] * s1 + self.a[2] * s2).powi(2))
        .sqrt();
        num / den
    }

    fn run(&self, x: &[f64], y: &mut Vec<f64>) {
        y.clear();
        if x.is_empty() {
            return;
        }
        // Start in steady state for the first value, so a step at the edge
        // does not ring.
        let x0 = x[0];
        let mut z1 = (1.0 - self.b[0]) * x0;
        let mut z2 = (self.b[2] - self.a[2]) * x0;
        for &xi in x {
            let yi = self.b[0] * xi + z1;
            z1 = self.b[1] * xi - self.a[1] * yi + z2;
            z2 = self.b[2] * xi - self.a[2] * yi;
            y.push(yi);
        }
    }

    /// Zero-phase filtering: odd-reflected padding at both ends (keeps a
    /// linear trend straight through the edges), forward pass, backward pass.
    pub fn filtfilt(&self, x: &[f64], pad: usize) -> Vec<f64> {
        let n = x.len();
        if n < 2 {
            return x.to_vec();
        }
        let pad = pad.min(n - 1);
        let mut ext = Vec::with_capacity(n + 2 * pad);
        for i in (1..=pad).rev() {
            ext.push(2.0 * x[0] - x[i]);
        }
        ext.extend_from_slice(x);
        for i in 1..=pad {
            ext.push(2.0 * x[n - 1] - x[n - 1 - i]);
        }
        let mut fwd = Vec::with_capacity(ext.len());
        self.run(&ext, &mut fwd);
        fwd.reverse();
        let mut back = Vec::with_capacity(ext.len());
        self.run(&fwd, &mut back);
        back.reverse();
        back[pad..pad + n].to_vec()
    }
}

/// Zero-lag low-pass of uniformly sampled data.
pub fn lowpass_filtfilt(
    x: &[f64],
    cutoff_hz: f64,
    sample_rate_hz: f64,
) -> Result<Vec<f64>, String> {
    let f = Biquad::butterworth_lowpass_filtfilt(cutoff_hz, sample_rate_hz)?;
    // Pad by about two cutoff periods, enough for the transient to die.
    let pad = ((2.0 * sample_rate_hz / cutoff_hz).ceil() as usize).max(6);
    Ok(f.filtfilt(x, pad))
}

/// Zero-lag fourth-order Butterworth low-pass (two second-order sections,
/// Q = 0.541 and 1.307, each run forward and back), its cutoff corrected so
/// that the double pass has −3 dB exactly at `cutoff_hz`:
/// `C = (√2 − 1)^(1/8)` for a fourth-order pass. Flatter below the cutoff
/// and steeper above than the second-order filter: a kick's third harmonic
/// at 0.75 of the cutoff keeps 95 % of its amplitude (second order: 77 %).
pub fn lowpass4_filtfilt(
    x: &[f64],
    cutoff_hz: f64,
    sample_rate_hz: f64,
) -> Result<Vec<f64>, String> {
    check_rates(cutoff_hz, sample_rate_hz)?;
    if cutoff_hz >= 0.45 * sample_rate_hz {
        return Err(format!(
            "cutoff {cutoff_hz} Hz is too close to the Nyquist frequency of {sample_rate_hz} Hz sampling"
        ));
    }
    let c = (SQRT_2 - 1.0).powf(0.125);
    let k = (PI * cutoff_hz / sample_rate_hz).tan() / c;
    let pad = ((2.0 * sample_rate_hz / cutoff_hz).ceil() as usize).max(6);
    let mut y = x.to_vec();
    for q in [
        1.0 / (2.0 * (PI / 8.0).cos()),
        1.0 / (2.0 * (3.0 * PI / 8.0).cos()),
    ] {
        y = Biquad::from_prewarped_q(k, q).filtfilt(&y, pad);
    }
    Ok(y)
}

/// A cutoff and a sample rate a filter can be designed for.
fn check_rates(cutoff_hz: f64, sample_rate_hz: f64) -> Result<(), String> {
    if cutoff_hz > 0.0
        && sample_rate_hz > 0.0
        && cutoff_hz.is_finite()
        && sample_rate_hz.is_finite()
    {
        Ok(())
    } else {
        Err(format!(
            "bad filter: cutoff {cutoff_hz} Hz at {sample_rate_hz} Hz"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fourth-order double pass: −3 dB at the cutoff, flat below it,
    /// steep above (sinusoids through the filter, 50 Hz sampling).
    #[test]
    fn fourth_order_double_pass_minus_3db_at_the_cutoff() {
        let fs = 50.0;
        let gain = |f: f64| -> f64 {
            let x: Vec<f64> = (0..2000)
                .map(|i| (2.0 * PI * f * i as f64 / fs).sin())
                .collect();
            let y = lowpass4_filtfilt(&x, 8.0, fs).unwrap();
            let (mut sx, mut sy) = (0.0, 0.0);
            for i in 500..1500 {
                sx += x[i] * x[i];
                sy += y[i] * y[i];
            }
            (sy / sx).sqrt()
        };
        let g3 = gain(8.0);
        println!(
            "gain at the cutoff {g3:.4}, at 0.75 of it {:.4}, at 1.5× {:.4}",
            gain(6.0),
            gain(12.0)
        );
        assert!((g3 - 10f64.powf(-3.0 / 20.0)).abs() < 0.01, "{g3}");
        assert!(gain(6.0) > 0.94);
        assert!(gain(12.0) < 0.05);
    }

    #[test]
    fn correction_factor_is_0_802() {
        assert!((double_pass_correction() - 0.802).abs() < 5e-4);
        // Reference: 6 Hz at 200 Hz gives a 7.48 Hz design cutoff (6 / C,
        // unwarped); mapped back through the prewarp it is 7.47 Hz.
        let design_hz = (PI * 6.0 / 200.0).tan() / double_pass_correction();
        let design_hz = design_hz.atan() * 200.0 / PI;
        assert!((design_hz - 7.48).abs() < 0.02, "{design_hz}");
    }

    /// The acceptance: −3 dB at 6.0 ± 0.1 Hz after the double pass
    /// at 50, 200 and 1000 Hz, found by bisection on the response and
    /// confirmed by filtering a sinusoid.
    #[test]
    fn double_pass_minus_3db_at_6_hz() {
        for fs in [50.0, 200.0, 1000.0] {
            let f = Biquad::butterworth_lowpass_filtfilt(6.0, fs).unwrap();
            let target = 10f64.powf(-3.0 / 20.0);
            let (mut lo, mut hi) = (0.1, fs / 2.0 - 0.1);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if f.magnitude(mid, fs).powi(2) > target {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            assert!((lo - 6.0).abs() < 0.1, "fs {fs}: -3 dB at {lo} Hz");
            // Time domain: a 6 Hz sine comes out at 10^(-3/20) ≈ 0.708.
            let n = (fs * 20.0) as usize;
            let x: Vec<f64> = (0..n)
                .map(|i| (2.0 * PI * 6.0 * i as f64 / fs).sin())
                .collect();
            let y = f.filtfilt(&x, 100);
            let mid = &y[n / 4..3 * n / 4];
            let amp = mid.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!((amp - 0.708).abs() < 0.01, "fs {fs}: amplitude {amp}");
        }
    }

    #[test]
    fn zero_lag_and_trend_preserving() {
        let fs = 200.0;
        let x: Vec<f64> = (0..2000).map(|i| 3.0 + 0.5 * i as f64 / fs).collect();
        let y = lowpass_filtfilt(&x, 6.0, fs).unwrap();
        let worst = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // Odd padding keeps a ramp straight: what is left is the start-up
        // transient decayed over the padding, far below a millimetre.
        assert!(worst < 1e-5, "{worst}");
        // A slow sine passes with no phase shift.
        let s: Vec<f64> = (0..4000)
            .map(|i| (2.0 * PI * 1.0 * i as f64 / fs).sin())
            .collect();
        let y = lowpass_filtfilt(&s, 6.0, fs).unwrap();
        let peak = (1000..1200).max_by(|&a, &b| y[a].total_cmp(&y[b])).unwrap();
        let true_peak = (1000..1200).max_by(|&a, &b| s[a].total_cmp(&s[b])).unwrap();
        assert_eq!(peak, true_peak);
    }

    #[test]
    fn bad_settings_are_errors() {
        assert!(Biquad::butterworth_lowpass_filtfilt(30.0, 50.0).is_err());
        assert!(Biquad::butterworth_lowpass_filtfilt(f64::NAN, 50.0).is_err());
        assert!(Biquad::butterworth_lowpass_filtfilt(6.0, 0.0).is_err());
    }
}
