//! The force-block calibration against the simulator's true gains.

mod common;

use poolside::acquisition::units::ForceCalibration;
use poolside::run::store::RunMeta;
use poolside::sim::daq::DaqSimConfig;

#[test]
fn calibration_recovers_true_gains_and_is_used_by_later_runs() {
    let root = common::scratch("calib");
    let session = root.join("2026-12-14_c");
    let s = session.to_str().unwrap();
    let (out, _) = common::ok(&["calibrate", "--simulate", "--session", s, "--record-s", "1"]);
    let path = std::path::PathBuf::from(out.lines().last().unwrap());
    let cal = ForceCalibration::load(&path).unwrap();
    let truth = DaqSimConfig::default().force_gain_counts_per_n;
    for (k, (block, true_gain)) in cal.blocks.iter().zip(truth).enumerate() {
        let err = (block.gain_counts_per_n - true_gain) / true_gain;
        println!(
            "block {}: gain {:.3} vs true {:.3} ({:+.4} %)",
            k + 1,
            block.gain_counts_per_n,
            true_gain,
            100.0 * err
        );
        assert!(err.abs() < 0.005);
    }
    assert!(out.contains("verification accepted"), "{out}");
    let run = common::record(&session, &["--duration", "1"]);
    let meta = RunMeta::load(&run).unwrap();
    assert_eq!(meta.calibration.id, cal.id);
    assert!(!meta.calibration.nominal);
    // With no load the forces read about zero in newtons.
    assert!(
        meta.summary.mean_force_n.unwrap().abs() < 0.5,
        "{:?}",
        meta.summary.mean_force_n
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// 198.5 N for 20 kg is rejected with the reason; 196.4 N is accepted.
#[test]
fn verification_rejects_a_wrong_weight() {
    let root = common::scratch("calib-reject");
    let s = root.join("2026-12-14_c");
    let s = s.to_str().unwrap();
    // The operator hung 20.235 kg (198.5 N) but entered 20 kg.
    let out = common::poolside(&[
        "calibrate",
        "--simulate",
        "--session",
        s,
        "--record-s",
        "1",
        "--verify-true-mass",
        "20.2345",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success());
    assert!(
        stdout.contains("verification rejected: read 198.5 N"),
        "{stdout}"
    );
    assert!(
        !root.join("2026-12-14_c/calibration").exists()
            || std::fs::read_dir(root.join("2026-12-14_c/calibration"))
                .unwrap()
                .count()
                == 0
    );
    let (stdout, _) = common::ok(&[
        "calibrate",
        "--simulate",
        "--session",
        s,
        "--record-s",
        "1",
        "--verify-true-mass",
        "20.0204",
    ]);
    assert!(
        stdout.contains("verification accepted: 196.4 N"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
