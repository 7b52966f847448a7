//! The DAQ's counts in physical units: metres of line from the encoder,
//! newtons from the force blocks, and the force-block calibration that gives
//! them.
//!
//! iDAQ's procedure (thesis appendix D): a no-load recording, a recording
//! with a hung weight (default 20 kg → 196.2 N), a gain and offset per block,
//! then a dummy run with the weight that must read m·g within about 0.5 %.
//! The calibration files (saving, loading, finding the newest) are
//! `run::calibration`'s.

use crate::analysis::stats::mean_sd_population;
use crate::protocol::daq::ENCODER_COUNTS_PER_REV;
use serde::{Deserialize, Serialize};

pub const CALIBRATION_SCHEMA: &str = "poolside.calibration";
pub const CALIBRATION_VERSION: u32 = 1;
/// iDAQ's 196.2 N for 20 kg.
pub const DEFAULT_G_M_S2: f64 = 9.81;
pub const DEFAULT_MASS_KG: f64 = 20.0;
/// Accept a verification within this fraction of m·g.
pub const ACCEPT_FRACTION: f64 = 0.005;
/// LVDT conditioning's nominal gain, used only until a calibration exists.
pub const NOMINAL_GAIN_COUNTS_PER_N: f64 = 800.0;
pub const DEFAULT_REEL_CIRCUMFERENCE_M: f64 = 0.3142;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BlockCalibration {
    pub offset_counts: f64,
    pub gain_counts_per_n: f64,
    pub noload_mean_counts: f64,
    pub loaded_mean_counts: f64,
    /// Standard deviation of the loaded recording, counts.
    pub noise_counts: f64,
    pub samples: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    pub expected_n: f64,
    pub measured_n: f64,
    pub error_fraction: f64,
    pub accepted: bool,
}

impl Verification {
    pub fn check(measured_n: f64, mass_kg: f64, g_m_s2: f64) -> Self {
        let expected_n = mass_kg * g_m_s2;
        let error_fraction = (measured_n - expected_n) / expected_n;
        Self {
            expected_n,
            measured_n,
            error_fraction,
            accepted: measured_n.is_finite() && error_fraction.abs() <= ACCEPT_FRACTION,
        }
    }

    /// What to tell the operator.
    pub fn message(&self) -> String {
        if self.accepted {
            format!(
                "verification accepted: {:.1} N for {:.1} N expected ({:+.2} %)",
                self.measured_n,
                self.expected_n,
                100.0 * self.error_fraction
            )
        } else {
            format!(
                "verification rejected: read {:.1} N but the weight gives {:.1} N ({:+.2} %, limit ±{:.1} %); \
                 check the weight hangs freely and repeat the calibration",
                self.measured_n,
                self.expected_n,
                100.0 * self.error_fraction,
                100.0 * ACCEPT_FRACTION
            )
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForceCalibration {
    pub schema: String,
    pub schema_version: u32,
    /// `calib_<date>_<time>`; named in each run.json that used it.
    pub id: String,
    pub created: String,
    pub mass_kg: f64,
    pub g_m_s2: f64,
    pub blocks: [BlockCalibration; 3],
    pub verification: Option<Verification>,
    /// True for the uncalibrated nominal gains.
    pub nominal: bool,
}

impl ForceCalibration {
    pub fn nominal() -> Self {
        let b = BlockCalibration {
            offset_counts: 0.0,
            gain_counts_per_n: NOMINAL_GAIN_COUNTS_PER_N,
            noload_mean_counts: 0.0,
            loaded_mean_counts: 0.0,
            noise_counts: 0.0,
            samples: 0,
        };
        Self {
            schema: CALIBRATION_SCHEMA.into(),
            schema_version: CALIBRATION_VERSION,
            id: "nominal".into(),
            created: String::new(),
            mass_kg: DEFAULT_MASS_KG,
            g_m_s2: DEFAULT_G_M_S2,
            blocks: [b; 3],
            verification: None,
            nominal: true,
        }
    }

    /// Fits each block from its no-load and loaded recordings.
    pub fn fit(
        id: String,
        noload: &[Vec<i32>; 3],
        loaded: &[Vec<i32>; 3],
        mass_kg: f64,
        g_m_s2: f64,
    ) -> Result<Self, String> {
        if !(mass_kg > 0.0 && mass_kg.is_finite()) {
            return Err(format!(
                "the calibration mass must be positive, got {mass_kg} kg"
            ));
        }
        let load_n = mass_kg * g_m_s2;
        let mut blocks = Vec::with_capacity(3);
        for k in 0..3 {
            let (m0, _) = counts_mean_sd(&noload[k])
                .ok_or(format!("block {}: the no-load recording is empty", k + 1))?;
            let (m1, sd1) = counts_mean_sd(&loaded[k])
                .ok_or(format!("block {}: the loaded recording is empty", k + 1))?;
            let gain = (m1 - m0) / load_n;
            if gain.abs() < 1.0 {
                return Err(format!(
                    "block {}: the weight changed the reading by only {:.0} counts; is the weight on block {}?",
                    k + 1,
                    m1 - m0,
                    k + 1
                ));
            }
            blocks.push(BlockCalibration {
                offset_counts: m0,
                gain_counts_per_n: gain,
                noload_mean_counts: m0,
                loaded_mean_counts: m1,
                noise_counts: sd1,
                samples: loaded[k].len(),
            });
        }
        Ok(Self {
            schema: CALIBRATION_SCHEMA.into(),
            schema_version: CALIBRATION_VERSION,
            id,
            created: chrono::Utc::now().to_rfc3339(),
            mass_kg,
            g_m_s2,
            blocks: [blocks[0], blocks[1], blocks[2]],
            verification: None,
            nominal: false,
        })
    }

    pub fn force_n(&self, k: usize, counts: f64, zero_counts: Option<f64>) -> f64 {
        let b = &self.blocks[k];
        (counts - zero_counts.unwrap_or(b.offset_counts)) / b.gain_counts_per_n
    }
}

/// Mean and population SD of raw counts (see [`mean_sd_population`]).
fn counts_mean_sd(v: &[i32]) -> Option<(f64, f64)> {
    mean_sd_population(v.iter().map(|&x| x as f64)).map(|m| (m.mean, m.sd))
}

/// Converts raw DAQ counts to metres and newtons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaqUnits {
    pub reel_circumference_m: f64,
    pub encoder_counts_per_rev: u32,
    pub force: ForceCalibration,
    /// Zero levels from Acquire Zero; they replace the calibration offsets.
    pub zero_counts: Option<[f64; 3]>,
}

impl Default for DaqUnits {
    fn default() -> Self {
        Self {
            reel_circumference_m: DEFAULT_REEL_CIRCUMFERENCE_M,
            encoder_counts_per_rev: ENCODER_COUNTS_PER_REV,
            force: ForceCalibration::nominal(),
            zero_counts: None,
        }
    }
}

impl DaqUnits {
    pub fn metres_per_count(&self) -> f64 {
        self.reel_circumference_m / self.encoder_counts_per_rev as f64
    }

    pub fn convert(&self, encoder: i32, force_counts: &[i32; 3]) -> (f64, [f64; 3]) {
        let line_m = encoder as f64 * self.metres_per_count();
        let mut f = [0.0; 3];
        for (k, out) in f.iter_mut().enumerate() {
            *out = self
                .force
                .force_n(k, force_counts[k] as f64, self.zero_counts.map(|z| z[k]));
        }
        (line_m, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn acceptance_limits() {
        // The figures: 198.5 N for 20 kg is out, 196.4 N is in.
        assert!(!Verification::check(198.5, 20.0, 9.81).accepted);
        assert!(Verification::check(196.4, 20.0, 9.81).accepted);
        assert!(!Verification::check(f64::NAN, 20.0, 9.81).accepted);
        let m = Verification::check(198.5, 20.0, 9.81).message();
        assert!(m.contains("rejected") && m.contains("198.5"), "{m}");
    }

    #[test]
    fn fit_recovers_gain_and_offset() {
        let noload = [vec![1000, 1002, 998], vec![-50, -50, -50], vec![0, 1, -1]];
        let load = 196.2;
        let loaded = [
            vec![(1000.0 + 800.0 * load) as i32; 3],
            vec![(-50.0 + 750.0 * load) as i32; 3],
            vec![(810.0 * load) as i32; 3],
        ];
        let c = ForceCalibration::fit("x".into(), &noload, &loaded, 20.0, 9.81).unwrap();
        assert!((c.blocks[0].gain_counts_per_n - 800.0).abs() < 0.01);
        assert!((c.blocks[1].gain_counts_per_n - 750.0).abs() < 0.01);
        assert!((c.force_n(0, 1000.0 + 800.0 * 50.0, None) - 50.0).abs() < 1e-3);
    }

    #[test]
    fn no_weight_is_a_clear_error() {
        let same = [vec![5, 5], vec![5, 5], vec![5, 5]];
        let e = ForceCalibration::fit("x".into(), &same, &same, 20.0, 9.81).unwrap_err();
        assert!(e.contains("block 1"), "{e}");
    }
}
