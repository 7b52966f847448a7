//! The DAQ plausibility checks over a recorded run (`daq.csv` read back) and
//! the run's list of flagged samples, `daq_flags.csv`. The checks themselves
//! are `acquisition::daq_checks`'s, the same the reader runs live.

use crate::acquisition::daq_checks::{DaqLimits, Observation, StreamChecks, check_stream, reason};
use crate::acquisition::units::DaqUnits;
use crate::protocol::daq::ENCODER_COUNTS_PER_REV;
use crate::run::store::{DaqRunInfo, DaqTable};

/// Flagged samples of a run, one row each (`daq.csv` itself is never
/// rewritten: its readers, old and new, see every sample as received).
pub const DAQ_FLAGS_FILE: &str = "daq_flags.csv";
/// A row names its sample by `seq`, `device_s` and `arrival_s` as in
/// `daq.csv` (the arrival time alone tells rows apart).
pub const DAQ_FLAGS_HEADER: &str = "seq,device_s,arrival_s,flags,reasons";

/// The bounds for a recorded run: the box's rate and ADC width from
/// `run.json` (else the rate estimated from the stream and 24 bits), the
/// reel's metres per count.
pub fn run_limits(table: &DaqTable, info: Option<&DaqRunInfo>) -> DaqLimits {
    let device = info.and_then(|i| i.reader.device.as_ref());
    let rate_hz = device
        .map(|d| f64::from(d.rate_hz))
        .filter(|r| *r > 0.0)
        .or_else(|| estimate_rate_hz(table))
        .unwrap_or(1000.0);
    DaqLimits::new(
        rate_hz,
        device.map_or(24, |d| d.adc_bits),
        run_metres_per_count(info),
    )
}

/// Line length per encoder count of a recorded run (its reel; else the
/// default reel).
pub fn run_metres_per_count(info: Option<&DaqRunInfo>) -> f64 {
    let mpc = info.map_or(0.0, |i| {
        i.reel_circumference_m / f64::from(ENCODER_COUNTS_PER_REV)
    });
    if mpc.is_finite() && mpc > 0.0 {
        mpc
    } else {
        DaqUnits::default().metres_per_count()
    }
}

/// The median device-time step between consecutive frames.
fn estimate_rate_hz(table: &DaqTable) -> Option<f64> {
    let mut steps: Vec<f64> = (1..table.len())
        .filter(|&i| table.seq[i] == table.seq[i - 1].wrapping_add(1))
        .map(|i| table.device_s[i] - table.device_s[i - 1])
        .filter(|d| *d > 0.0)
        .collect();
    if steps.is_empty() {
        return None;
    }
    let mid = steps.len() / 2;
    let (_, m, _) = steps.select_nth_unstable_by(mid, f64::total_cmp);
    Some(1.0 / *m)
}

/// The checks over a recorded `daq.csv`.
pub fn check_table(table: &DaqTable, lim: DaqLimits) -> StreamChecks {
    check_stream(
        lim,
        (0..table.len()).map(|i| Observation {
            seq: table.seq[i],
            device_s: table.device_s[i],
            arrival_s: table.arrival_s[i],
            encoder: table.encoder[i],
            force: [
                table.force_counts[0][i],
                table.force_counts[1][i],
                table.force_counts[2][i],
            ],
        }),
    )
}

/// `daq_flags.csv`: the flagged rows of `table`.
pub fn flags_csv(table: &DaqTable, checks: &StreamChecks) -> String {
    use std::fmt::Write as _;
    let mut s = String::from(DAQ_FLAGS_HEADER);
    s.push('\n');
    for (i, &f) in checks.flags.iter().enumerate() {
        if f != 0 {
            let _ = writeln!(
                s,
                "{},{:.6},{:.6},{f},{}",
                table.seq[i],
                table.device_s[i],
                table.arrival_s[i],
                reason::words(f)
            );
        }
    }
    s
}
