//! Shimmer3 IMUs: the simulator through the real reader over ptys, the
//! orientation filter and the joint angles against the virtual swimmer.

mod common;

use poolside::analysis::orientation::FilterSettings;
use poolside::body::ImuSegment;
use poolside::model::imu_angles::{SensorSeries, StillnessSettings, angles_from_sensors};
use poolside::protocol::shimmer::{
    ChannelId, DataPacket, DeviceCalibration, TICKS_PER_SECOND, channels_for_sensors, sensor_bits,
};
use poolside::sim::shimmer::{ShimmerSimConfig, simulate_offline};
use std::f64::consts::PI;

fn rms_deg(err: &[f64]) -> f64 {
    (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64)
        .sqrt()
        .to_degrees()
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Acceptance (d): the four sensors (noise, bias, scale errors, counts,
/// clipping, unknown mountings) over the full calibration posture and 20 s
/// of t1 swimming: each joint angle within 3° RMS of the truth.
#[test]
fn joint_angles_from_four_simulated_sensors_match_truth() {
    let channels = channels_for_sensors(
        sensor_bits::ACCEL_LN | sensor_bits::GYRO | sensor_bits::MAG | sensor_bits::ACCEL_WR,
        Default::default(),
    );
    let rate = 512.0;
    let mut series = Vec::new();
    let mut cfg0 = None;
    for seg in ImuSegment::ALL {
        let cfg = ShimmerSimConfig::for_segment(seg, 11);
        let duration = cfg.posture.swim_start_s() + 20.0;
        let cal = DeviceCalibration::default().select(&cfg.ranges());
        let mut s = SensorSeries::default();
        for (_, t, raw) in simulate_offline(&cfg, &channels, rate, duration) {
            let k = cal.convert(
                &DataPacket {
                    timestamp_ticks: 0,
                    raw,
                },
                &channels,
            );
            let ln = k.accel_ln_m_s2.unwrap();
            let wr = k.accel_wr_m_s2.unwrap();
            let accel = if ln.iter().all(|v| v.abs() < 20.0) {
                ln
            } else {
                wr
            };
            s.push(
                t,
                accel,
                k.gyro_rad_s.unwrap(),
                k.mag_gauss.map(|m| m.map(|v| v * 100.0)),
            );
        }
        series.push((seg, s));
        cfg0.get_or_insert(cfg);
    }
    let cfg = cfg0.unwrap();
    let refs: Vec<_> = series.iter().map(|(g, s)| (*g, s)).collect();
    let (angles, cal) = angles_from_sensors(
        &refs,
        200.0,
        FilterSettings::default(),
        &StillnessSettings::default(),
    )
    .unwrap();
    println!("calibration: stand {:?}, lie {:?}", cal.stand_s, cal.lie_s);
    let body = cfg.physics().body;
    let swim0 = cfg.posture.swim_start_s();
    let mut errs = [vec![], vec![], vec![], vec![]];
    for i in 0..angles.len() {
        let t = angles.t_s[i];
        if t < swim0 {
            continue;
        }
        let j = body.joint_angles(t);
        errs[0].push(wrap(angles.knee[i] - j.knee));
        errs[1].push(wrap(angles.hip[i] - j.hip));
        errs[2].push(wrap(angles.pelvis_thorax[i] - j.pelvis_thorax));
        errs[3].push(wrap(angles.pelvic_pitch[i] - j.pelvic_pitch));
    }
    let names = ["knee", "hip", "pelvis_thorax", "pelvic_pitch"];
    for (n, e) in names.iter().zip(&errs) {
        println!("{n}: RMS error {:.2}° over {} samples", rms_deg(e), e.len());
    }
    for (n, e) in names.iter().zip(&errs) {
        assert!(e.len() > 3900);
        assert!(rms_deg(e) <= 3.0, "{n}: {:.2}°", rms_deg(e));
    }
    let _ = (TICKS_PER_SECOND, ChannelId::AccelLnX);
}

use crossbeam_channel::{Receiver, bounded};
use poolside::acquisition::shimmer::{
    ImuEvent, ImuReaderStats, ImuSample, ShimmerReader, ShimmerReaderConfig,
};
use poolside::clock::SessionClock;
use poolside::protocol::shimmer::{HostCommand, TIMESTAMP_MODULUS};
use poolside::sim::shimmer::ShimmerSimulator;
use std::time::Duration;

fn drain(rx: &Receiver<ImuEvent>, into: &mut Vec<ImuSample>) {
    while let Ok(e) = rx.try_recv() {
        if let ImuEvent::Sample(s) = e {
            into.push(s);
        }
    }
}

/// Streams `seconds` from one simulator through the real reader.
fn stream(
    cfg: ShimmerSimConfig,
    seconds: f64,
) -> (Vec<ImuSample>, ImuReaderStats, ShimmerSimulator) {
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
    let end = std::time::Instant::now() + Duration::from_secs_f64(seconds);
    while std::time::Instant::now() < end {
        std::thread::sleep(Duration::from_millis(50));
        drain(&rx, &mut samples);
    }
    let stats = reader.stop();
    drain(&rx, &mut samples);
    (samples, stats, sim)
}

/// Acceptance (a): inquiry, 512 Hz, sensors, 20 s of streaming, stop, over
/// a pty: the count within 0.5 % of 512 × 20 and none lost.
#[test]
fn reader_configures_streams_and_stops_over_a_pty() {
    let (samples, stats, sim) = stream(ShimmerSimConfig::for_segment(ImuSegment::Thigh, 2), 20.0);
    let rec = sim.record();
    println!(
        "received {} packets, reader counted {} lost {}; simulator generated {} sent {}; commands {:?}",
        samples.len(),
        stats.packets,
        stats.lost_packets,
        rec.packets_generated,
        rec.packets_sent,
        rec.commands
    );
    let expected = 512.0 * 20.0;
    assert!(
        (samples.len() as f64 - expected).abs() <= 0.005 * expected,
        "{} packets",
        samples.len()
    );
    assert_eq!(stats.lost_packets, 0);
    assert_eq!(stats.protocol_errors, 0, "{stats:?}");
    assert_eq!(
        samples.len() as u64,
        rec.packets_sent,
        "every packet sent arrived"
    );
    for cmd in [
        HostCommand::Inquiry,
        HostCommand::SetSamplingRate { ticks: 64 },
        HostCommand::SetSensors {
            bits: poolside::acquisition::shimmer::DEFAULT_SENSORS,
        },
        HostCommand::StartStreaming,
        HostCommand::StopStreaming,
    ] {
        assert!(rec.commands.contains(&cmd), "{cmd:?} not sent");
    }
    assert!(
        samples
            .windows(2)
            .all(|w| w[1].device_ticks - w[0].device_ticks == 64)
    );
    let dev = stats.device.as_ref().unwrap();
    assert_eq!(dev.rate_hz, 512.0);
    assert_eq!(dev.gyro_range_dps, 2000);
    // Standing still: the accelerometer reads 1 g (±0.2 m/s²: bias and noise).
    let a = samples[100].units.accel_ln_m_s2.unwrap();
    let g = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    assert!((g - 9.81).abs() < 0.2, "{g}");
    let fit = stats.clock_fits.last().unwrap();
    println!(
        "clock fit: drift {:+.1} ppm (device simulated {:+.1} ppm fast), residual rms {:.3} ms",
        fit.map.drift_ppm,
        sim.config.drift_ppm,
        fit.residual_rms_s * 1e3
    );
    // A device clock that runs fast maps to session time with a slope below 1.
    // Over 20 s the slope resolves to about (spread of the fastest arrivals)
    // / 20 s: a few ppm on a quiet machine, tens of ppm when the cores are
    // saturated (seen: 40 ppm with three compiles running); the fit itself
    // is checked to 0.2 ms in clock::tests.
    assert!((fit.map.drift_ppm + sim.config.drift_ppm).abs() < 60.0);
}

/// Acceptance (b): a 20 s stream that starts about 5 s before the 24-bit
/// timestamp rolls over (512 s) maps onto continuous session times: on the
/// final fit (what the angles use) every step is the period to within 1 µs;
/// online, once the fit has two seconds of data, no step differs from the
/// period by more than one period (the online line still moves when a
/// packet arrives faster than any before; under a heavily loaded machine
/// that is a few ms), and the step across the rollover is within 0.5 ms.
#[test]
fn timestamp_rollover_maps_to_continuous_session_times() {
    let cfg = ShimmerSimConfig {
        clock_start_ticks: u64::from(TIMESTAMP_MODULUS) - (5.3 * 32768.0) as u64,
        ..ShimmerSimConfig::for_segment(ImuSegment::Pelvis, 3)
    };
    let (samples, stats, _sim) = stream(cfg, 20.0);
    let m = u64::from(TIMESTAMP_MODULUS);
    let first = samples.first().unwrap().device_ticks;
    let last = samples.last().unwrap().device_ticks;
    println!(
        "{} packets, device ticks {first}..{last} (rollover at {m}: {:.2} s in), lost {}",
        samples.len(),
        (m - first) as f64 / 32768.0,
        stats.lost_packets
    );
    assert!(
        first < m && last > m + 10 * 32768,
        "the stream must cross the rollover"
    );
    assert!((m - first) as f64 / 32768.0 > 4.0);
    assert_eq!(stats.lost_packets, 0);
    let period = 64.0 / 32768.0;
    let mut worst: f64 = 0.0;
    let settled = samples[0].t_s + 2.0;
    for w in samples.windows(2) {
        let step = w[1].t_s - w[0].t_s;
        if w[0].t_s > settled {
            worst = worst.max((step - period).abs());
            assert!((step - period).abs() < period, "online step {step}");
        }
        if w[0].device_ticks < m && w[1].device_ticks >= m {
            println!("step across the rollover: {:.4} ms", step * 1e3);
            assert!((step - period).abs() < 0.5e-3);
        }
    }
    let map = stats.clock_fits.last().unwrap().map;
    let mut worst_refit: f64 = 0.0;
    for w in samples.windows(2) {
        let step = map.map(w[1].device_s) - map.map(w[0].device_s);
        worst_refit = worst_refit.max((step - period).abs());
    }
    println!(
        "largest online step error {:.3} ms, after the refit {:.2e} s",
        worst * 1e3,
        worst_refit
    );
    assert!(worst_refit < 1e-6);
}

use poolside::run::imu::{IMU_ANGLES_FILE, ImuOptions, ImuSummary};
use poolside::sim::shimmer::{CalibrationPosture, spawn_four};
use poolside::sim::swimmer::SwimmerParams;
use poolside::station::imu::{ImuRecorder, ImuSensorSpec};

/// Four sensors at 512 Hz through ptys, the real readers and the recorder:
/// the files, no lost packets, and joint angles against the truth (3° RMS,
/// as the offline test) after a short calibration posture.
#[test]
fn four_sensors_record_files_and_joint_angles_over_ptys() {
    let dir = common::scratch("imu-four");
    let clock = SessionClock::start();
    let epoch = std::time::Instant::now();
    let posture = CalibrationPosture {
        stand_s: 4.0,
        transition_s: 1.5,
        lie_s: 3.0,
        ramp_s: 1.5,
    };
    let swimmer = SwimmerParams::default();
    let sims = spawn_four(&swimmer, posture, 5, epoch).unwrap();
    let specs: Vec<_> = sims
        .iter()
        .map(|s| ImuSensorSpec::new(s.config.segment, s.path()))
        .collect();
    let rec = ImuRecorder::start(clock, &dir, &specs, ImuOptions::default()).unwrap();
    std::thread::sleep(Duration::from_secs(20));
    let summary = rec.stop().unwrap();
    let loaded = ImuSummary::load(&dir).unwrap();
    assert_eq!(loaded.sensors.len(), 4);
    assert_eq!(
        loaded.angles.as_ref().map(|a| a.samples),
        summary.angles.as_ref().map(|a| a.samples)
    );
    for (x, sim) in summary.sensors.iter().zip(&sims) {
        let r = sim.record();
        println!(
            "{}: {} packets, {} lost, rate {:.3} Hz, sim sent {}",
            x.segment,
            x.reader.packets,
            x.reader.lost_packets,
            x.measured_rate_hz.unwrap(),
            r.packets_sent
        );
        assert_eq!(x.reader.lost_packets, 0);
        // The reader releases a packet once the next one confirms its
        // timestamp, so the very last one sent before Stop may still be
        // waiting: at most one, never a gap.
        assert!(
            r.packets_sent - x.reader.packets <= 1,
            "{} of {}",
            x.reader.packets,
            r.packets_sent
        );
        assert!((x.measured_rate_hz.unwrap() - 512.0).abs() < 0.1);
        let text = std::fs::read_to_string(dir.join(&x.file)).unwrap();
        assert_eq!(text.lines().count() as u64, x.reader.packets + 1);
        assert!(text.starts_with("t_s,device_s,arrival_s,device_ticks,accel_ln_x_m_s2"));
    }
    let cal = summary
        .calibration
        .as_ref()
        .expect("calibration posture found");
    println!("calibration: stand {:?}, lie {:?}", cal.stand_s, cal.lie_s);
    // Truth at each row: trial time = session time − the epoch's session time.
    let epoch_s = clock.at_s(epoch);
    let body = sims[0].config.physics().body;
    let text = std::fs::read_to_string(dir.join(IMU_ANGLES_FILE)).unwrap();
    let mut errs = [vec![], vec![], vec![], vec![]];
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        let t = v[0] - epoch_s;
        if t < posture.swim_start_s() {
            continue;
        }
        let j = body.joint_angles(t);
        for (k, truth) in [j.knee, j.hip, j.pelvis_thorax, j.pelvic_pitch]
            .into_iter()
            .enumerate()
        {
            errs[k].push(wrap(v[1 + k].to_radians() - truth));
        }
    }
    for (n, e) in ["knee", "hip", "pelvis_thorax", "pelvic_pitch"]
        .iter()
        .zip(&errs)
    {
        println!("{n}: RMS error {:.2}° over {} rows", rms_deg(e), e.len());
        assert!(e.len() > 1500);
        assert!(rms_deg(e) <= 3.0, "{n}");
    }
}

use poolside::analysis::orientation::OrientationFilter;
use poolside::protocol::shimmer::{HostDecoder, HostEvent};
use poolside::sim::shimmer::SensorErrors;

/// Acceptance (d), second part: a segment lying still for three minutes
/// with a gyro bias of up to 1 °/s per axis that the filter is not told
/// about (plus noise and the other sensor errors): after the first minute
/// its orientation moves less than 1° per minute and stays within 2° of
/// the truth (the gravity and field references hold it; the bias estimate
/// converges with a 20 s time constant).
#[test]
fn a_static_segment_does_not_drift() {
    let cfg = ShimmerSimConfig {
        posture: CalibrationPosture {
            stand_s: 1.0,
            transition_s: 1.0,
            lie_s: 400.0,
            ramp_s: 1.0,
        },
        errors: SensorErrors {
            gyro_bias_dps: 1.0,
            ..SensorErrors::default()
        },
        ..ShimmerSimConfig::for_segment(ImuSegment::Pelvis, 4)
    };
    let channels = channels_for_sensors(
        sensor_bits::ACCEL_LN | sensor_bits::GYRO | sensor_bits::MAG,
        Default::default(),
    );
    let cal = DeviceCalibration::default().select(&cfg.ranges());
    let physics = cfg.physics();
    let mut f = OrientationFilter::new(FilterSettings::default());
    let mut last = None;
    let mut at = Vec::new();
    let mut next_check = 3.0;
    for (_, t, raw) in simulate_offline(&cfg, &channels, 512.0, 184.0) {
        let k = cal.convert(
            &DataPacket {
                timestamp_ticks: 0,
                raw,
            },
            &channels,
        );
        let dt = last.map_or(0.0, |l| t - l);
        last = Some(t);
        f.update(
            k.gyro_rad_s.unwrap(),
            k.accel_ln_m_s2.unwrap(),
            k.mag_gauss,
            dt,
        );
        if t >= next_check {
            at.push((t, f.quaternion(), physics.true_reading(t).sensor_to_earth));
            next_check += 60.0;
        }
    }
    println!("{:?} bias {:?}", f.stats, f.bias());
    assert!(at.len() >= 4, "{}", at.len());
    // From the first minute on (the bias estimate has settled from the
    // unknown 1 °/s), the orientation must stay put.
    let (t0, q0, _) = at[1];
    for &(t, q, truth) in &at[2..] {
        let moved = q0.angle_to(&q).to_degrees();
        let minutes = (t - t0) / 60.0;
        println!(
            "after {minutes:.0} min: moved {moved:.3}° ({:.3}°/min), error vs truth {:.2}°",
            moved / minutes,
            q.angle_to(&truth).to_degrees()
        );
        assert!(moved / minutes < 1.0);
        assert!(q.angle_to(&truth).to_degrees() < 2.0);
    }
}

/// Acceptance (e), decoder level: random bytes, an inquiry with an unknown
/// channel id and a truncated response are counted and skipped; valid
/// frames after them still decode. Never a panic.
#[test]
fn garbage_unknown_channels_and_truncation_are_counted() {
    let mut rng = poolside::rng::Rng::new(99);
    for round in 0..200 {
        let mut d = HostDecoder::new();
        d.expect(&HostCommand::Inquiry);
        let n = 1 + (rng.next_u64() % 3000) as usize;
        let bytes: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
        for chunk in bytes.chunks(1 + round % 37) {
            let _ = d.push(chunk);
        }
        let _ = d.flush();
        assert_eq!(d.stats().bytes_in, n as u64);
    }
    // An inquiry listing channel 0x3F (no such channel), then a good one.
    let mut d = HostDecoder::new();
    d.expect(&HostCommand::Inquiry);
    let bad = [
        0xFF, 0x02, 0x40, 0x00, 0, 0, 0, 0, 0x03, 0x01, 0x00, 0x3F, 0x01,
    ];
    let good = [0x02, 0x40, 0x00, 0, 0, 0, 0, 0x01, 0x01, 0x00];
    let mut ev = d.push(&bad);
    ev.extend(d.push(&good));
    ev.extend(d.flush());
    assert!(d.stats().unknown_channel_ids >= 1, "{:?}", d.stats());
    assert!(d.stats().invalid_responses >= 1);
    assert!(
        ev.iter()
            .any(|e| matches!(e, HostEvent::Inquiry(i) if i.channels == vec![ChannelId::AccelLnX])),
        "{ev:?}"
    );
    // A truncated firmware-version response at the end of input.
    let mut d = HostDecoder::new();
    d.expect(&HostCommand::GetFirmwareVersion);
    let _ = d.push(&[0xFF, 0x2F, 0x03, 0x00]);
    let _ = d.flush();
    assert!(d.stats().truncated_responses >= 1, "{:?}", d.stats());
}

/// Acceptance (e), through the reader: a link that corrupts bytes and a
/// device that loses packets. Every packet the simulator dropped or garbled
/// is counted as lost, no garbled packet is taken as data, and the reader
/// resynchronises and keeps streaming.
#[test]
fn reader_counts_corruption_and_losses_and_resyncs() {
    let cfg = ShimmerSimConfig {
        corrupt_byte_rate: 0.0005,
        drop_packet_rate: 0.005,
        ..ShimmerSimConfig::for_segment(ImuSegment::Shank, 8)
    };
    let (samples, stats, sim) = stream(cfg, 8.0);
    let rec = sim.record();
    let got: std::collections::BTreeSet<u64> = samples.iter().map(|s| s.device_ticks).collect();
    let (first, last) = (
        samples[0].device_ticks,
        samples.last().unwrap().device_ticks,
    );
    let bad: std::collections::BTreeSet<u64> = rec
        .dropped
        .iter()
        .chain(&rec.corrupted)
        .copied()
        .filter(|t| (first..=last).contains(t))
        .collect();
    let missing = (last - first) / 64 + 1 - got.len() as u64;
    println!(
        "{} packets; simulator dropped {} and corrupted {} in range; reader lost {} (missing {missing}), skipped {} bytes, {} implausible, {} protocol errors",
        samples.len(),
        rec.dropped.len(),
        rec.corrupted.len(),
        stats.lost_packets,
        stats.skipped_bytes,
        stats.implausible_packets,
        stats.protocol_errors
    );
    assert!(bad.len() > 10, "the faults were not exercised");
    assert_eq!(stats.lost_packets, missing);
    for t in &rec.dropped {
        assert!(!got.contains(t), "a dropped packet appeared");
    }
    // A garbled packet is either rejected or has a clean timestamp and
    // plausible values; at least the rejected ones are counted.
    assert!(stats.protocol_errors > 0);
    assert!(
        missing
            >= rec
                .dropped
                .iter()
                .filter(|t| (first..=last).contains(t))
                .count() as u64
    );
    assert!(
        missing <= bad.len() as u64 + 2,
        "clean packets lost: {missing} > {}",
        bad.len()
    );
    assert!(samples.len() > 8 * 512 * 9 / 10);
}

/// A drop-out: the simulated link goes at 3 s and comes back 1.5 s later
/// behind the same stable path; the reader reports it, reconnects,
/// streams again and counts the outage apart from losses.
#[test]
fn reader_reconnects_after_a_dropout() {
    let link = std::env::temp_dir().join(format!("poolside-imu-link-{}", std::process::id()));
    let cfg = ShimmerSimConfig {
        disconnect_after_s: Some(3.0),
        reconnect_after_s: Some(1.5),
        link: Some(link),
        ..ShimmerSimConfig::for_segment(ImuSegment::Sternum, 6)
    };
    let (samples, stats, sim) = stream(cfg, 9.0);
    let rec = sim.record();
    println!(
        "{} packets, lost {}, in outages {}, disconnects {:?}, sim {:?}",
        samples.len(),
        stats.lost_packets,
        stats.missing_in_outages,
        stats.disconnects,
        rec.disconnects
    );
    assert_eq!(stats.disconnects.len(), 1);
    assert!(stats.disconnects[0].reconnected_at_s.is_some());
    assert_eq!(stats.lost_packets, 0);
    assert!(rec.streams_started >= 2);
    // The outage spans about 1.5 s plus the reconnect, i.e. several hundred packets.
    assert!(
        stats.missing_in_outages > 512,
        "{}",
        stats.missing_in_outages
    );
    let after = samples
        .iter()
        .filter(|s| s.t_s > stats.disconnects[0].reconnected_at_s.unwrap())
        .count();
    assert!(after > 512 * 3, "{after} packets after the reconnect");
    assert!(
        samples
            .windows(2)
            .all(|w| w[1].device_ticks > w[0].device_ticks)
    );
    // One clock throughout: the outage does not start a new fit.
    assert_eq!(stats.clock_fits.len(), 1);
}

/// pyshimmer 1.0 drives `poolside sim shimmer` (skipped, with a note, when
/// python3 or pyshimmer is missing).
#[test]
fn pyshimmer_talks_to_the_simulator() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let ok = Command::new("python3")
        .args(["-c", "import pyshimmer"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        println!("SKIPPED: python3 with pyshimmer 1.0 not found (pip install pyshimmer==1.0.0)");
        return;
    }
    let mut sim = Command::new(common::bin())
        .args(["sim", "shimmer", "--segment", "thigh"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(sim.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/pyshimmer_compat.py");
    let out = Command::new("python3")
        .args([script, line.trim()])
        .output()
        .unwrap();
    drop(sim.stdin.take());
    let _ = sim.wait();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success());
    assert!(stdout.contains("pyshimmer compatibility: ok"));
}

/// Acceptance (f): `poolside record --simulate --sim-imus` saves the four
/// IMU files and the joint angles; `poolside inspect` prints each sensor's
/// rate, losses and clock fit.
#[test]
fn record_with_simulated_imus_and_inspect() {
    let root = common::scratch("imu-record");
    let session = root.join("2026-12-14_imu");
    let run = common::record(
        &session,
        &["--duration", "24", "--sim-imus", "--zero-s", "0.5"],
    );
    for seg in ImuSegment::ALL {
        let f = run.join(format!("imu_{seg}.csv"));
        let n = std::fs::read_to_string(&f).unwrap().lines().count();
        assert!(n > 512 * 20, "{f:?}: {n} lines");
    }
    let angles = std::fs::read_to_string(run.join("imu_angles.csv")).unwrap();
    assert!(angles.starts_with("t_s,knee_deg,hip_deg,pelvis_thorax_deg,pelvic_pitch_deg"));
    assert!(angles.lines().count() > 200 * 20);
    let (out, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    println!("{out}");
    for seg in ImuSegment::ALL {
        assert!(out.contains(&format!("IMU {:<8}", seg.name())), "{seg}");
    }
    assert_eq!(out.matches("Hz measured").count(), 4);
    assert_eq!(out.matches("0 lost (timestamp gaps)").count(), 4);
    assert_eq!(out.matches("  clock fit     offset").count(), 4);
    assert!(out.contains("IMU angles"));
}
