//! Issue 13, point 5: plausibility at the edge. Devices that lie with valid
//! checksums (the simulators' content faults, through the real readers over
//! ptys), a Shimmer stream with corrupted bytes (it has no checksum), and
//! requested devices that fail. Each case checks what is kept (raw data,
//! good samples, counts) and what is reported (run.json, warnings, inspect,
//! the exit code).

mod common;

use crossbeam_channel::bounded;
use poolside::acquisition::shimmer::{ImuEvent, ShimmerReader, ShimmerReaderConfig};
use poolside::body::ImuSegment;
use poolside::clock::SessionClock;
use poolside::run::daq_flags::DAQ_FLAGS_FILE;
use poolside::run::store::{DaqTable, RunMeta, RunStatus, Signals};
use poolside::sim::shimmer::{ShimmerSimConfig, ShimmerSimulator};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// `poolside record --simulate` without a camera; (exit code, run folder,
/// stderr). The run folder is stdout's last line, printed on success and
/// on a device failure alike.
fn record(session: &Path, extra: &[&str]) -> (Option<i32>, PathBuf, String) {
    let mut args = vec![
        "record",
        "--simulate",
        "--no-camera",
        "--session",
        session.to_str().unwrap(),
        "--athlete",
        "P1",
        "--zero-s",
        "0.5",
    ];
    args.extend_from_slice(extra);
    let out = common::poolside(&args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let run = PathBuf::from(
        stdout
            .lines()
            .last()
            .unwrap_or_else(|| panic!("no run folder\n{stderr}"))
            .trim(),
    );
    (out.status.code(), run, stderr)
}

fn inspect(run: &Path) -> String {
    common::ok(&["inspect", run.to_str().unwrap()]).0
}

/// The longest run of consecutive samples sharing one online `t_s`.
fn longest_same_t(t: &[f64]) -> usize {
    let (mut best, mut cur) = (1, 1);
    for w in t.windows(2) {
        cur = if (w[1] - w[0]).abs() < 1e-7 {
            cur + 1
        } else {
            1
        };
        best = best.max(cur);
    }
    best
}

/// Short lies, each a few samples: one timestamp 0.5 s back, five force
/// counts of 0x7FFFFFFF, one encoder spike, one sequence number 2·10⁹ ahead.
/// Kept: every sample in daq.csv as received; the derived signals without
/// the liars, on one clock fit of sane drift. Reported: the counts in
/// run.json and inspect, the warnings, daq_flags.csv; exit 0 (the box did
/// not fail).
#[test]
fn short_lies_are_flagged_and_left_out_of_the_signals() {
    let root = common::scratch("lies-short");
    let (code, run, stderr) = record(
        &root.join("2026-12-18_ls"),
        &[
            "--duration",
            "6",
            "--content-fault",
            "timestamp@2.3=-0.5x1",
            "--content-fault",
            "force@2.6=2147483647x5",
            "--content-fault",
            "encoder@2.9=+100000x1",
            "--content-fault",
            "sequence@3.2=+2000000000x1",
        ],
    );
    assert_eq!(code, Some(0), "{stderr}");
    let meta = RunMeta::load(&run).unwrap();
    assert_eq!(meta.status, RunStatus::Complete);
    let daq = meta.daq.as_ref().unwrap();
    let p = daq.plausibility;
    println!("{p:?}\nwarnings: {:#?}", meta.warnings);
    assert_eq!(p.adc_out_of_range, 5, "{p:?}");
    assert_eq!(p.encoder_jumps, 1, "{p:?}");
    assert_eq!(p.encoder_steps_bridged, 0, "{p:?}");
    assert_eq!(p.sequence_jumps, 1, "{p:?}");
    assert_eq!(p.timestamp_jumps, 2, "out and back: {p:?}");
    assert_eq!(p.timestamp_glitch_samples, 1, "{p:?}");
    assert_eq!(p.flagged_samples, 8, "{p:?}");
    assert_eq!(p.clock_segments, 1, "the glitch resumed the clock: {p:?}");
    // Nothing recorded is lost: the liars are in daq.csv as received.
    let t = DaqTable::read(&run.join("daq.csv"), false).unwrap();
    assert_eq!(t.len() as u64, daq.samples);
    assert_eq!(
        t.force_counts[0]
            .iter()
            .filter(|&&c| c == 0x7FFF_FFFF)
            .count(),
        5
    );
    assert!(t.seq.iter().any(|&s| s > 1_000_000_000));
    // The online clock: no run of samples with one time (before: ~30).
    let same = longest_same_t(&t.t_s);
    assert!(same <= 2, "{same} consecutive samples share a t_s");
    // Listed, and left out of the signals.
    let flags = std::fs::read_to_string(run.join(DAQ_FLAGS_FILE)).unwrap();
    assert_eq!(flags.lines().count(), 1 + 8, "{flags}");
    assert_eq!(
        flags.matches("force counts beyond the ADC range").count(),
        5
    );
    assert_eq!(flags.matches("timestamp glitch").count(), 1);
    assert_eq!(flags.matches("sequence jump").count(), 1);
    assert_eq!(flags.matches("encoder jump").count(), 1);
    let sig = Signals::read(&run.join("signals.csv")).unwrap();
    assert_eq!(sig.t_s.len(), t.len() - 8);
    assert!(
        sig.t_s.windows(2).all(|w| w[1] > w[0]),
        "signals out of order"
    );
    let fmax = sig.force_total_n.iter().fold(0.0f64, |m, f| m.max(f.abs()));
    assert!(fmax < 2000.0, "force {fmax} N");
    let v = meta.summary.mean_velocity_m_s.unwrap();
    assert!(v > 0.5 && v < 3.0, "mean velocity {v} m/s");
    for f in &daq.reader.clock_fits {
        if f.packets > 1000 {
            assert!(f.map.drift_ppm.abs() < 1000.0, "{f:?}");
        }
    }
    let rate = daq.measured_rate_hz.unwrap();
    assert!((rate - 1000.0).abs() < 10.0, "{rate} Hz");
    // The sequence jump is not believed as losses.
    assert!(daq.reader.missing_frames < 10, "{:?}", daq.reader);
    let w = meta.warnings.join("\n");
    for words in [
        "outside the 24-bit ADC's range",
        "faster than the tow line can move",
        "more than the device time allows",
        "came back to its timeline",
        "DAQ plausibility: ",
    ] {
        assert!(w.contains(words), "no warning with '{words}':\n{w}");
    }
    let out = inspect(&run);
    println!("{out}");
    assert!(
        out.contains("plausibility  8 samples flagged (left out of the signals): 2 timestamp jumps (1 glitch samples), 1 sequence jumps, 1 encoder jumps (0 bridged), 5 force counts beyond the ADC; 1 clock segments"),
        "{out}"
    );
    assert!(!out.contains("2000000000 missing"), "{out}");
    let _ = std::fs::remove_dir_all(&root);
}

/// Lasting lies: the device clock jumps +1000 s and stays there, the encoder
/// jumps 2·10⁹ counts and counts on, the sequence is renumbered 2·10⁹ ahead.
/// Before: one fit with a drift of −998 004 ppm, 1871.64 Hz, 89.7 m/s mean
/// velocity. Now: two clock segments of sane drift, the true rate, the
/// encoder jump bridged, one sample flagged per lie.
#[test]
fn lasting_jumps_start_a_new_clock_and_are_bridged() {
    let root = common::scratch("lies-lasting");
    let (code, run, stderr) = record(
        &root.join("2026-12-18_ll"),
        &[
            "--duration",
            "6",
            "--content-fault",
            "timestamp@2.3=+1000",
            "--content-fault",
            "encoder@2.8=+2000000000",
            "--content-fault",
            "sequence@3.3=+2000000000",
        ],
    );
    assert_eq!(code, Some(0), "{stderr}");
    let meta = RunMeta::load(&run).unwrap();
    let daq = meta.daq.as_ref().unwrap();
    let p = daq.plausibility;
    println!(
        "{p:?}\nfits: {:#?}\nrate {:?} Hz, mean velocity {:?} m/s, distance {:?} m",
        daq.reader.clock_fits,
        daq.measured_rate_hz,
        meta.summary.mean_velocity_m_s,
        meta.summary.distance_m
    );
    assert_eq!(p.timestamp_jumps, 1, "{p:?}");
    assert_eq!(p.clock_segments, 2, "{p:?}");
    assert_eq!(p.timestamp_glitch_samples, 0, "{p:?}");
    assert_eq!(p.encoder_jumps, 1, "{p:?}");
    assert_eq!(p.encoder_steps_bridged, 1, "{p:?}");
    assert_eq!(p.sequence_jumps, 1, "{p:?}");
    assert_eq!(p.flagged_samples, 2, "{p:?}");
    assert_eq!(daq.reader.clock_fits.len(), 2);
    for f in &daq.reader.clock_fits {
        assert!(f.map.drift_ppm.abs() < 1000.0, "{f:?}");
    }
    let rate = daq.measured_rate_hz.unwrap();
    assert!((rate - 1000.0).abs() < 10.0, "{rate} Hz");
    let v = meta.summary.mean_velocity_m_s.unwrap();
    assert!(v > 0.5 && v < 3.0, "mean velocity {v} m/s");
    let d = meta.summary.distance_m.unwrap();
    let span = daq.last_t_s.unwrap() - daq.first_t_s.unwrap();
    assert!(
        d > 0.5 * span && d < 3.0 * span,
        "distance {d} m in {span} s"
    );
    assert!(daq.reader.missing_frames < 10, "{:?}", daq.reader);
    let sig = Signals::read(&run.join("signals.csv")).unwrap();
    assert!(sig.t_s.windows(2).all(|w| w[1] > w[0]));
    assert!(
        sig.t_s.windows(2).all(|w| w[1] - w[0] < 0.01),
        "a hole in the derived time line"
    );
    let t = DaqTable::read(&run.join("daq.csv"), false).unwrap();
    assert!(longest_same_t(&t.t_s) <= 2);
    let w = meta.warnings.join("\n");
    assert!(w.contains("clock jumped +1000."), "{w}");
    assert!(w.contains("bridged"), "{w}");
    let out = inspect(&run);
    assert!(
        out.contains("1 timestamp jumps (0 glitch samples)"),
        "{out}"
    );
    assert!(out.contains("1 encoder jumps (1 bridged)"), "{out}");
    assert!(out.contains("; 2 clock segments"), "{out}");
    assert!(out.contains("clock fit 2"), "{out}");
    let _ = std::fs::remove_dir_all(&root);
}

/// No false alarms: a clean simulated run (with the four IMUs) reports zero
/// of every new count, no plausibility warning, no flags file, exit 0.
#[test]
fn a_clean_run_flags_nothing() {
    let root = common::scratch("lies-clean");
    let (code, run, stderr) = record(
        &root.join("2026-12-18_lc"),
        &["--duration", "8", "--sim-imus"],
    );
    assert_eq!(code, Some(0), "{stderr}");
    let meta = RunMeta::load(&run).unwrap();
    let daq = meta.daq.as_ref().unwrap();
    assert_eq!(
        daq.plausibility.flagged_samples, 0,
        "{:?}",
        daq.plausibility
    );
    assert_eq!(daq.plausibility.timestamp_jumps, 0);
    assert_eq!(daq.plausibility.clock_segments, 1);
    assert_eq!(daq.reader.flagged_samples, 0);
    assert_eq!(daq.reader.timestamp_jumps, 0);
    assert!(!run.join(DAQ_FLAGS_FILE).exists());
    assert_eq!(meta.imu.len(), 4, "{:?}", meta.imu);
    for x in &meta.imu {
        assert_eq!(x.out_of_range_packets, 0, "{x:?}");
        assert_eq!(x.timestamp_misfits, 0, "{x:?}");
        assert_eq!(x.lost_packets, 0, "{x:?}");
        assert!(x.failed.is_none(), "{x:?}");
        assert!(x.packets > 512 * 6, "{x:?}");
    }
    assert!(
        !meta
            .warnings
            .iter()
            .any(|w| w.contains("plausibility") || w.contains("IMU")),
        "{:?}",
        meta.warnings
    );
    let sig = Signals::read(&run.join("signals.csv")).unwrap();
    assert_eq!(sig.t_s.len() as u64, daq.samples);
    let out = inspect(&run);
    assert!(
        out.contains("plausibility  0 samples flagged (left out of the signals): 0 timestamp jumps (0 glitch samples), 0 sequence jumps, 0 encoder jumps (0 bridged), 0 force counts beyond the ADC; 1 clock segments"),
        "{out}"
    );
    assert_eq!(
        out.matches("plausibility  0 packets dropped: 0 out of range, 0 timestamps off the stream")
            .count(),
        4,
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// A requested IMU that cannot be opened: a warning in run.json (and its
/// row), the run saved, exit 1 (before: only stderr, `"warnings": []`,
/// exit 0); with --continue-without-failed-devices the same run, exit 0.
#[test]
fn a_failed_imu_is_a_warning_and_a_failing_exit_unless_told_to_continue() {
    let root = common::scratch("imu-failed");
    let session = root.join("2026-12-18_if");
    let missing = root.join("no-such-rfcomm");
    let imu = format!("shank={}", missing.display());
    for (extra, want) in [
        (None, Some(1)),
        (Some("--continue-without-failed-devices"), Some(0)),
    ] {
        let mut args = vec!["--duration", "2", "--imu", imu.as_str()];
        args.extend(extra);
        let (code, run, stderr) = record(&session, &args);
        println!("{extra:?}: exit {code:?}\n{stderr}");
        assert_eq!(code, want, "{stderr}");
        let meta = RunMeta::load(&run).unwrap();
        assert_eq!(meta.status, RunStatus::Complete);
        assert!(meta.daq.as_ref().unwrap().samples > 1500);
        assert_eq!(meta.imu.len(), 1);
        let f = meta.imu[0]
            .failed
            .as_deref()
            .expect("the failure is recorded");
        assert!(f.contains("no-such-rfcomm"), "{f}");
        assert!(
            meta.warnings
                .iter()
                .any(|w| w.starts_with("IMU failed: ") && w.contains("no-such-rfcomm")),
            "{:?}",
            meta.warnings
        );
        if want == Some(1) {
            assert!(
                stderr.contains("requested device(s) failed")
                    && stderr.contains("--continue-without-failed-devices"),
                "{stderr}"
            );
        }
        let out = inspect(&run);
        assert!(out.contains("warning  IMU failed: "), "{out}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// A DAQ stream that dies for good mid-run: the run is saved with its cut,
/// and the exit is 1 unless told to continue.
#[test]
fn a_daq_that_dies_is_a_failing_exit_unless_told_to_continue() {
    let root = common::scratch("daq-died");
    let (code, run, stderr) = record(
        &root.join("2026-12-18_dd"),
        &["--duration", "5", "--disconnect-after", "3"],
    );
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("the DAQ stream was cut"), "{stderr}");
    let meta = RunMeta::load(&run).unwrap();
    assert_eq!(meta.status, RunStatus::Complete);
    assert!(meta.daq.as_ref().unwrap().cut.is_some());
    let _ = std::fs::remove_dir_all(&root);
}

fn shimmer_stream(
    cfg: ShimmerSimConfig,
    seconds: f64,
) -> (
    Vec<poolside::acquisition::shimmer::ImuSample>,
    poolside::acquisition::shimmer::ImuReaderStats,
    ShimmerSimulator,
) {
    let sim = ShimmerSimulator::spawn(cfg.clone(), None).unwrap();
    let (tx, rx) = bounded(1 << 16);
    let reader = ShimmerReader::start(
        ShimmerReaderConfig {
            segment: cfg.segment,
            port: sim.path().to_path_buf(),
            rate_hz: 512.0,
            ..Default::default()
        },
        SessionClock::start(),
        tx,
    )
    .unwrap();
    let mut samples = Vec::new();
    let drain = |samples: &mut Vec<_>| {
        while let Ok(e) = rx.try_recv() {
            if let ImuEvent::Sample(s) = e {
                samples.push(s);
            }
        }
    };
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        std::thread::sleep(Duration::from_millis(50));
        drain(&mut samples);
    }
    let stats = reader.stop();
    drain(&mut samples);
    (samples, stats, sim)
}

/// Every stored sample is possible for the configured sensors (±16 g wide
/// range, 12-bit low-noise ADC, ±2000 °/s, ±1.3 Ga, 10 % margin), and the
/// timestamps of what is stored are increasing on the sampling grid.
fn assert_all_possible(samples: &[poolside::acquisition::shimmer::ImuSample]) {
    let g16 = 16.0 * 9.806_65 * 1.1;
    for s in samples {
        if let Some(a) = s.units.accel_wr_m_s2 {
            assert!(a.iter().all(|v| v.abs() <= g16), "{a:?}");
        }
        if let Some(w) = s.units.gyro_rad_s {
            assert!(w.iter().all(|v| v.to_degrees().abs() <= 2200.0), "{w:?}");
        }
        if let Some(m) = s.units.mag_gauss {
            assert!(m.iter().all(|v| v.abs() <= 1.43), "{m:?}");
        }
    }
    assert!(
        samples.windows(2).all(|w| {
            let step = w[1].device_ticks.wrapping_sub(w[0].device_ticks);
            w[1].device_ticks > w[0].device_ticks && (step % 64).min(64 - step % 64) <= 2
        }),
        "timestamps out of order or off the grid"
    );
}

/// 1 % of the Shimmer's bytes corrupted (before: 68 of 3758 stored samples
/// beyond 16 g). No stored sample is impossible; the dropped packets are
/// counted; the losses are the packets really missing.
#[test]
fn shimmer_corruption_at_one_percent_stores_nothing_impossible() {
    let cfg = ShimmerSimConfig {
        corrupt_byte_rate: 0.01,
        ..ShimmerSimConfig::for_segment(ImuSegment::Shank, 4)
    };
    let (samples, stats, sim) = shimmer_stream(cfg, 8.0);
    let rec = sim.record();
    let corrupted: std::collections::BTreeSet<u64> = rec.corrupted.iter().copied().collect();
    let stored_corrupted = samples
        .iter()
        .filter(|s| corrupted.contains(&s.device_ticks))
        .count();
    let (first, last) = (
        samples[0].device_ticks,
        samples.last().unwrap().device_ticks,
    );
    // A stored timestamp may be up to 2 ticks off the grid: round.
    let missing = (last - first + 32) / 64 + 1 - samples.len() as u64;
    println!(
        "1 %: {} stored, simulator corrupted {}; dropped {} out of range, {} timestamps off the stream; lost {} (missing {missing}); {stored_corrupted} stored samples had a corrupted (in-range) byte",
        samples.len(),
        rec.corrupted.len(),
        stats.out_of_range_packets,
        stats.timestamp_misfits,
        stats.lost_packets
    );
    assert!(rec.corrupted.len() > 500, "the fault was not exercised");
    assert_all_possible(&samples);
    assert!(stats.out_of_range_packets > 50, "{stats:?}");
    // `missing` sees only the gaps between stored samples; the reader also
    // counts a gap before packets it then dropped as impossible, which can
    // fall after the last stored one (seen: 1 in some runs, by timing).
    assert!(
        (missing..=missing + 2).contains(&stats.lost_packets),
        "lost {} for {missing} missing between stored samples",
        stats.lost_packets
    );
    assert!(missing <= rec.corrupted.len() as u64 + rec.dropped.len() as u64);
    assert!(samples.len() > 8 * 512 * 6 / 10);
    assert_on_the_clock(&samples, &stats);
}

/// The clock: no stored sample maps to before its own arrival by more than
/// the fit's jitter allowance, or to more than 2 s before it (before: fit
/// errors up to 41 s), and no fit has a drift of more than 2000 ppm. (The
/// arrival delay itself depends on the load of the machine: up to 0.8 s
/// seen with a load average of 18.)
fn assert_on_the_clock(
    samples: &[poolside::acquisition::shimmer::ImuSample],
    stats: &poolside::acquisition::shimmer::ImuReaderStats,
) {
    let worst = samples
        .iter()
        .map(|s| s.arrival_s - s.t_s)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| {
            (lo.min(d), hi.max(d))
        });
    println!(
        "arrival − t_s from {:.4} to {:.4} s; fits {:?}",
        worst.0,
        worst.1,
        stats
            .clock_fits
            .iter()
            .map(|f| (f.packets, f.map.drift_ppm, f.residual_rms_s))
            .collect::<Vec<_>>()
    );
    assert!(
        worst.0 > -0.05,
        "a sample mapped {} s after its arrival",
        -worst.0
    );
    assert!(
        worst.1 < 2.0,
        "a sample mapped {} s before its arrival",
        worst.1
    );
    for f in &stats.clock_fits {
        assert!(f.map.drift_ppm.abs() < 2000.0, "{f:?}");
    }
}

/// 20 % of the bytes corrupted (before: `389320 lost` in 8 s and clock-fit
/// errors up to 41 s). The losses cannot exceed what the elapsed time
/// allows, the clock stays sane, nothing impossible is stored.
#[test]
fn shimmer_corruption_at_twenty_percent_gives_plausible_counts() {
    let cfg = ShimmerSimConfig {
        corrupt_byte_rate: 0.2,
        ..ShimmerSimConfig::for_segment(ImuSegment::Thigh, 5)
    };
    let seconds = 8.0;
    let (samples, stats, _sim) = shimmer_stream(cfg, seconds);
    println!(
        "20 %: {} stored; lost {}, dropped {} out of range and {} timestamps off the stream, {} protocol errors, {} resets, fits {:?}",
        samples.len(),
        stats.lost_packets,
        stats.out_of_range_packets,
        stats.timestamp_misfits,
        stats.protocol_errors,
        stats.device_resets,
        stats
            .clock_fits
            .iter()
            .map(|f| (f.packets, f.residual_max_s, f.map.drift_ppm))
            .collect::<Vec<_>>()
    );
    assert_all_possible(&samples);
    let made = (seconds + 2.0) * 512.0;
    assert!(
        (stats.lost_packets as f64) < made,
        "{} lost in {seconds} s",
        stats.lost_packets
    );
    assert!(stats.out_of_range_packets + stats.timestamp_misfits > 0);
    assert_on_the_clock(&samples, &stats);
}

/// No false alarms from a clean Shimmer stream.
#[test]
fn a_clean_shimmer_stream_drops_nothing() {
    let (samples, stats, sim) =
        shimmer_stream(ShimmerSimConfig::for_segment(ImuSegment::Pelvis, 6), 5.0);
    assert_eq!(stats.out_of_range_packets, 0, "{stats:?}");
    assert_eq!(stats.timestamp_misfits, 0, "{stats:?}");
    assert_eq!(stats.lost_packets, 0);
    assert_eq!(samples.len() as u64, sim.record().packets_sent);
    assert_all_possible(&samples);
}

/// A requested IMU that dies mid-run (a `poolside sim shimmer` whose link
/// goes 4 s after it starts and never comes back): the run keeps the other
/// devices and what the IMU sent, run.json says it failed, exit 1.
#[test]
fn an_imu_that_dies_mid_run_is_a_failure() {
    use std::io::BufRead as _;
    let root = common::scratch("imu-died");
    let mut sim = std::process::Command::new(common::bin())
        .args([
            "sim",
            "shimmer",
            "--segment",
            "shank",
            "--disconnect-after",
            "4",
        ])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(sim.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let imu = format!("shank={}", line.trim());
    let (code, run, stderr) = record(
        &root.join("2026-12-18_id"),
        &["--duration", "7", "--imu", imu.as_str()],
    );
    drop(sim.stdin.take());
    let _ = sim.wait();
    println!("exit {code:?}\n{stderr}");
    assert_eq!(code, Some(1), "{stderr}");
    let meta = RunMeta::load(&run).unwrap();
    assert_eq!(meta.status, RunStatus::Complete);
    assert!(meta.daq.as_ref().unwrap().samples > 5000);
    let x = &meta.imu[0];
    let f = x.failed.as_deref().expect("the failure is in run.json");
    println!("{x:?}");
    assert!(
        f.contains("dropped out") || f.contains("did not start"),
        "{f}"
    );
    if f.contains("dropped out") {
        assert!(x.packets > 0, "{x:?}");
        assert!(run.join("imu_shank.csv").exists());
    }
    assert!(meta.warnings.iter().any(|w| w.starts_with("IMU failed: ")));
    let _ = std::fs::remove_dir_all(&root);
}
