//! Benchmarks printed by `poolside bench` (figures, not asserted timings).

use crate::acquisition::daq::DaqReaderConfig;
use crate::acquisition::units::DaqUnits;
use crate::clock::SessionClock;
use crate::protocol::daq::{DeviceMessage, FrameDecoder, MAX_FRAME, Sample};
use crate::sim::daq::{DaqSimConfig, DaqSimulator};
use crate::station::recorder::Station;
use std::time::Instant;

/// CPU seconds (user + system) used by this process so far.
pub fn cpu_seconds() -> f64 {
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage writes into the struct we own.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return f64::NAN;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// Peak resident memory, MiB.
pub fn max_rss_mib() -> f64 {
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: as above.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    ru.ru_maxrss as f64 / 1024.0
}

pub fn daq(seconds: f64, rate_hz: u16, analog: u8) -> Result<(), String> {
    // 1. Pure decode throughput.
    let n_frames = 1_000_000u32;
    let mut stream = Vec::with_capacity(n_frames as usize * 48);
    let mut b = [0u8; MAX_FRAME];
    for i in 0..n_frames {
        let s = Sample {
            seq: i,
            t_us: i.wrapping_mul(1000),
            encoder: i as i32,
            force: [1000, -2000, 3000],
            flags: 0,
            n_analog: analog,
            analog: [7; 8],
        };
        let n = s.to_frame().encode(&mut b);
        stream.extend_from_slice(&b[..n]);
    }
    let mut dec = FrameDecoder::new();
    let t0 = Instant::now();
    let mut got = 0u64;
    for chunk in stream.chunks(4096) {
        dec.push(chunk, |f| {
            if let Ok(DeviceMessage::Sample(_)) = DeviceMessage::from_frame(&f) {
                got += 1;
            }
        });
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "decode: {got} frames of {} bytes in {:.3} s = {:.1} MB/s, {:.2} M frames/s ({:.0}x a {rate_hz} Hz box)",
        stream.len() / n_frames as usize,
        dt,
        stream.len() as f64 / dt / 1e6,
        got as f64 / dt / 1e6,
        got as f64 / dt / rate_hz as f64
    );

    // 2. Real time over a pty: simulator → reader → recorder.
    let sim = DaqSimulator::spawn(DaqSimConfig::default()).map_err(|e| e.to_string())?;
    let clock = SessionClock::start();
    let cfg = DaqReaderConfig {
        port: sim.path().to_path_buf(),
        rate_hz,
        analog_channels: analog,
        ..Default::default()
    };
    let cpu0 = cpu_seconds();
    let mut station = Station::start(clock, cfg, DaqUnits::default()).map_err(|e| e.to_string())?;
    let w0 = Instant::now();
    let samples = station.capture(seconds);
    let wall = w0.elapsed().as_secs_f64();
    let stats = station.shutdown().unwrap_or_default();
    let cpu = cpu_seconds() - cpu0;
    let seq_gaps: u64 = samples
        .windows(2)
        .map(|w| w[1].seq.wrapping_sub(w[0].seq).saturating_sub(1) as u64)
        .sum();
    let max_latency = samples
        .iter()
        .map(|s| s.arrival_s - s.t_s)
        .fold(0.0, f64::max);
    let fit = stats.clock_fits.last();
    println!(
        "soak: {seconds:.0} s at {rate_hz} Hz with {analog} analog channels: {} samples (expected {:.0}), {} lost in sequence, reader missing {}, CRC errors {}",
        samples.len(),
        seconds * rate_hz as f64,
        seq_gaps,
        stats.missing_frames,
        stats.crc_errors
    );
    println!(
        "soak: CPU {:.2} s over {:.1} s wall ({:.1} % of one core, simulator included); peak RSS {:.1} MiB",
        cpu,
        wall,
        100.0 * cpu / wall,
        max_rss_mib()
    );
    if let Some(f) = fit {
        println!(
            "soak: clock fit drift {:+.2} ppm (simulated +40), residual rms {:.3} ms, max arrival delay {:.3} ms",
            f.map.drift_ppm,
            f.residual_rms_s * 1e3,
            max_latency * 1e3
        );
    }
    drop(sim);
    if seq_gaps > 0 || stats.missing_frames > 0 {
        return Err(format!(
            "{} frames lost",
            seq_gaps.max(stats.missing_frames)
        ));
    }
    Ok(())
}

/// Seek-and-decode times on a 60 s, 50 fps synthetic video.
pub fn video(seconds: f64, fps: f64, seeks: usize) -> Result<(), String> {
    use crate::protocol::image::RgbImage;
    use crate::sim::render::{RenderSettings, add_noise, render};
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    use crate::video::avi::{AviReader, AviWriter};
    let dir = std::env::temp_dir().join(format!("poolside-bench-video-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let path = dir.join("video.avi");
    let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
    let s = RenderSettings::default();
    let n = (seconds * fps).round() as usize;
    let mut img = RgbImage::new(s.width, s.height);
    let mut rng = crate::rng::Rng::new(7);
    let mut w = AviWriter::create(
        &path,
        s.width as u32,
        s.height as u32,
        fps.round() as u32,
        1,
    )
    .map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    for k in 0..n {
        render(&sw, k as f64 / fps, (k / 40 % 2) as f64, &s, &mut img);
        add_noise(&mut img, 2.0, &mut rng);
        w.push(&img.encode_jpeg(85).map_err(|e| e.to_string())?)
            .map_err(|e| e.to_string())?;
    }
    w.finish().map_err(|e| e.to_string())?;
    let make = t0.elapsed().as_secs_f64();
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    println!(
        "video: {n} frames {}×{} rendered+encoded in {make:.1} s ({:.2} ms per frame), {:.1} MB",
        s.width,
        s.height,
        make * 1e3 / n as f64,
        size as f64 / 1e6
    );
    let mut r = AviReader::open(&path).map_err(|e| e.to_string())?;
    let mut times = Vec::with_capacity(seeks);
    for _ in 0..seeks {
        let i = (rng.next_u64() % n as u64) as usize;
        let t = Instant::now();
        let f = r.decode(i)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(f);
    }
    times.sort_by(f64::total_cmp);
    let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    println!(
        "video: seek + decode of {seeks} random frames: median {:.2} ms, p95 {:.2} ms, max {:.2} ms",
        q(0.5),
        q(0.95),
        q(1.0)
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// `poolside bench imu`: four simulated Shimmer3s at `rate_hz` through
/// ptys, the real readers and the IMU recorder, for `seconds`.
pub fn imu(seconds: f64, rate_hz: f64) -> Result<(), String> {
    use crate::run::imu::ImuOptions;
    use crate::sim::shimmer::{CalibrationPosture, spawn_four};
    use crate::station::imu::{ImuRecorder, ImuSensorSpec};
    if !(seconds > 0.0 && rate_hz > 0.0) {
        return Err("--seconds and --rate must be positive".into());
    }
    let dir = std::env::temp_dir().join(format!("poolside-bench-imu-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let clock = SessionClock::start();
    let sims = spawn_four(
        &crate::sim::swimmer::SwimmerParams::default(),
        CalibrationPosture::default(),
        1,
        Instant::now(),
    )
    .map_err(|e| e.to_string())?;
    let specs: Vec<_> = sims
        .iter()
        .map(|s| ImuSensorSpec::new(s.config.segment, s.path()))
        .collect();
    let cpu0 = cpu_seconds();
    let w0 = Instant::now();
    let rec = ImuRecorder::start(
        clock,
        &dir,
        &specs,
        ImuOptions {
            rate_hz,
            ..Default::default()
        },
    )
    .map_err(|e| e.to_string())?;
    std::thread::sleep(std::time::Duration::from_secs_f64(seconds));
    let cpu_stream = cpu_seconds() - cpu0;
    let wall = w0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let summary = rec.stop().map_err(|e| e.to_string())?;
    let stop_s = t1.elapsed().as_secs_f64();
    let mut lost = 0;
    for x in &summary.sensors {
        let r = &x.reader;
        lost += r.lost_packets;
        println!(
            "imu {:<8} {} packets (expected {:.0}), {} lost, {} protocol errors, measured {:.3} Hz{}",
            x.segment.name(),
            r.packets,
            seconds * rate_hz,
            r.lost_packets,
            r.protocol_errors,
            x.measured_rate_hz.unwrap_or(f64::NAN),
            x.refit.map_or(String::new(), |f| format!(
                ", clock drift {:+.1} ppm, residual rms {:.3} ms",
                f.map.drift_ppm,
                f.residual_rms_s * 1e3
            ))
        );
    }
    println!(
        "imu: CPU {:.2} s over {:.1} s wall streaming = {:.1} % of one core (4 simulators, 4 readers, recorder and live filters); stop (refit, posture calibration, fusion, angles) {:.2} s; peak RSS {:.1} MiB",
        cpu_stream,
        wall,
        100.0 * cpu_stream / wall,
        stop_s,
        max_rss_mib()
    );
    match (&summary.angles, &summary.angles_error) {
        (Some(a), _) => println!("imu: {} joint-angle rows in {}", a.samples, dir.display()),
        (None, Some(e)) => println!("imu: no angles: {e}"),
        _ => {}
    }
    drop(sims);
    if lost > 0 {
        return Err(format!("{lost} IMU packets lost"));
    }
    Ok(())
}

/// The muscle step on a `kicks`-kick virtual-swimmer run at `rate_hz`.
pub fn muscles(kicks: f64, rate_hz: f64) -> Result<(), String> {
    use crate::model::musculoskeletal::model::{Lengths, ModelDef};
    use crate::model::musculoskeletal::{Motion, MusculoSettings, solve};
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
    let model = ModelDef::default_model().scale(
        &Lengths::from_swimmer(&sw.lengths, sw.params.height_m),
        sw.params.mass_kg,
        1.0,
    )?;
    let t_end = kicks / sw.params.kick_frequency_hz;
    let t: Vec<f64> = (0..=(t_end * 50.0) as usize)
        .map(|k| k as f64 / 50.0)
        .collect();
    let poses: Vec<_> = t.iter().map(|&x| sw.pose(x)).collect();
    let motion = Motion::from_poses(&model, &t, &poses).map_err(|e| e.to_string())?;
    let settings = MusculoSettings {
        sample_rate_hz: rate_hz,
        ..Default::default()
    };
    let t0 = Instant::now();
    let r = solve(&model, &motion, &[], &settings).map_err(|e| e.to_string())?;
    let total = t0.elapsed().as_secs_f64();
    println!(
        "muscles: {kicks} kicks, {} samples at {rate_hz} Hz, {} muscles, {} actuated dofs: {:.3} s",
        r.t_s.len(),
        r.muscle_names.len(),
        model.joints.iter().filter(|j| j.actuated).count(),
        total
    );
    for (stage, s) in &r.timings_s {
        println!("muscles:   {stage:<18} {:.4} s", s);
    }
    println!(
        "muscles: {} infeasible samples, max balance error {:.2e} N·m, mean max activity {:.3}, W+ {:.0} J, W- {:.0} J",
        r.infeasible.len(),
        r.max_balance_error_nm,
        r.mean_max_activity,
        r.muscle_work_positive_j,
        r.muscle_work_negative_j
    );
    Ok(())
}

/// A synthetic solver input: the virtual swimmer's true points (t1) for
/// `kicks` kicks at 50 fps, the measured velocity at 1 kHz.
pub fn synthetic_solve_input(kicks: usize) -> crate::model::chain::SolveInput {
    synthetic_solve_input_for(kicks, crate::sim::swimmer::Technique::T1)
}

/// The same for either technique preset.
pub fn synthetic_solve_input_for(
    kicks: usize,
    technique: crate::sim::swimmer::Technique,
) -> crate::model::chain::SolveInput {
    crate::demo::virtual_solve_input(kicks, technique, crate::sim::swimmer::Dynamics::Prescribed)
}

pub fn solve(kicks: usize, technique: crate::sim::swimmer::Technique) -> Result<(), String> {
    let input = synthetic_solve_input_for(kicks.max(1), technique);
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..15 {
        let t0 = Instant::now();
        let out = crate::model::chain::solve_chain(&input).map_err(|e| e.to_string())?;
        times.push(t0.elapsed().as_secs_f64());
        last = Some(out);
    }
    times.sort_by(f64::total_cmp);
    let out = last.expect("ran");
    println!(
        "solve: {} frames, {} kicks, {} samples x {} strips: median {:.2} ms, min {:.2} ms (15 runs)",
        out.points.frames(),
        out.kicks.len(),
        out.lighthill.t_s.len(),
        out.lighthill.strip_a_m.len(),
        times[times.len() / 2] * 1e3,
        times[0] * 1e3
    );
    for (name, s) in &out.timings {
        println!("  {name:<16} {:.3} ms", s * 1e3);
    }
    println!(
        "  mean thrust {:.1} N, peak {:.1} N, St {:.3}",
        out.lighthill.mean_thrust_n,
        out.lighthill.peak_thrust_n,
        out.strouhal.unwrap_or(f64::NAN)
    );
    if let Some(m) = &out.muscles {
        println!(
            "  W_O {:.0} J, W_M {:.0} J (W+ {:.0}, W- {:.0}), eta_P {}, mean max activity {:.3}, legs:trunk {}, C_S {} J/m, {} infeasible samples",
            out.lighthill.work_out_j,
            m.muscle_work_j,
            m.muscle_work_positive_j,
            m.muscle_work_negative_j,
            out.propulsive_efficiency
                .map(|e| format!("{e:.3}"))
                .unwrap_or("-".into()),
            m.mean_max_activity,
            m.legs_to_trunk_activity
                .map(|e| format!("{e:.2}"))
                .unwrap_or("-".into()),
            out.cost_of_transport_j_per_m
                .map(|e| format!("{e:.0}"))
                .unwrap_or("-".into()),
            m.infeasible.len()
        );
    }
    Ok(())
}

/// Renders one frame of the virtual swimmer as the synthetic camera does
/// (the frame period ends at `end_s`; exposure and blur as `rs` says;
/// sensor noise; not interlaced), for tests and benchmarks. Returns the
/// instant the true positions belong to: mid-exposure.
pub fn render_exposure(
    sw: &crate::sim::swimmer::VirtualSwimmer,
    end_s: f64,
    fps: f64,
    rs: &crate::sim::render::RenderSettings,
    rng: &mut crate::rng::Rng,
    scratch: &mut crate::sim::render::ExposureScratch,
    out: &mut crate::protocol::image::RgbImage,
) -> f64 {
    use crate::sim::render;
    let (a, b) = render::exposure_window(end_s, 1.0 / fps, rs);
    render::render_exposure(sw, a, b, 0.0, rs, scratch, out);
    render::add_noise(out, rs.noise_sd, rng);
    0.5 * (a + b)
}

pub fn tracking(frames: usize) -> Result<(), String> {
    use crate::body::MARKED;
    use crate::protocol::image::RgbImage;
    use crate::rng::Rng;
    use crate::sim::render::{RenderSettings, view_at};
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    use crate::video::tracking::{TrackerSettings, detect, track};
    let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
    let rs = RenderSettings {
        motion_blur: true,
        noise_sd: 2.0,
        ..Default::default()
    };
    let fps = 50.0;
    let mut rng = Rng::new(7);
    let (mut img, mut scratch) = (RgbImage::new(rs.width, rs.height), Default::default());
    let (mut jpegs, mut t_mid) = (Vec::new(), Vec::new());
    for k in 0..frames.max(3) {
        let t = render_exposure(
            &sw,
            1.0 + (k + 1) as f64 / fps,
            fps,
            &rs,
            &mut rng,
            &mut scratch,
            &mut img,
        );
        t_mid.push(t);
        jpegs.push(img.encode_jpeg(85).map_err(|e| e.to_string())?);
    }
    let ts = TrackerSettings::default();
    let (mut t_dec, mut t_det) = (0.0, Vec::new());
    let mut dets = Vec::new();
    for j in &jpegs {
        let a = Instant::now();
        let im = RgbImage::decode_jpeg(j).map_err(|e| e.to_string())?;
        let b = Instant::now();
        dets.push(detect(&im, &ts));
        t_det.push(b.elapsed().as_secs_f64());
        t_dec += (b - a).as_secs_f64();
    }
    let a = Instant::now();
    let tr = track(&dets, &ts);
    let t_asg = a.elapsed().as_secs_f64();
    let n = jpegs.len() as f64;
    let mut se = [0.0; 10];
    let mut low = 0;
    for (f, &t) in tr.frames.iter().zip(&t_mid) {
        let v = view_at(&sw, t, &rs);
        let pose = sw.pose(t);
        for l in MARKED {
            let p = v.to_px(pose.get(l), &rs);
            let q = f.points[l.index()];
            se[l.index()] += (p[0] - q.px[0]).powi(2) + (p[1] - q.px[1]).powi(2);
            if q.confidence < crate::body::points::LOW_CONFIDENCE {
                low += 1;
            }
        }
    }
    let mut sorted = t_det.clone();
    sorted.sort_by(f64::total_cmp);
    let q = |p: f64| sorted[((sorted.len() - 1) as f64 * p).round() as usize] * 1e3;
    let mean_det = t_det.iter().sum::<f64>() / n * 1e3;
    println!(
        "tracking {}x{} (t1, blur over a 1/{fps:.0} s exposure, noise 2, JPEG 85), {} frames",
        rs.width,
        rs.height,
        jpegs.len()
    );
    println!(
        "  detection per frame: median {:.2} ms, p95 {:.2} ms, max {:.2} ms; assignment {:.3} ms/frame; detection + assignment {:.2} ms/frame (mean); JPEG decode {:.2} ms/frame",
        q(0.5),
        q(0.95),
        q(1.0),
        t_asg / n * 1e3,
        mean_det + t_asg / n * 1e3,
        t_dec / n * 1e3
    );
    println!(
        "  RMS error {:.3} px over all markers; low-confidence points {low}",
        (se.iter().sum::<f64>() / (n * MARKED.len() as f64)).sqrt()
    );
    for l in MARKED {
        println!("    {:<13} {:.3} px", l.name(), (se[l.index()] / n).sqrt());
    }
    Ok(())
}

/// `poolside bench fuzz`: every target (or one), a line of figures each;
/// with `replay`, one saved input through one target outside the harness.
pub fn fuzz(
    target: &str,
    inputs: u64,
    seed: u64,
    save: &std::path::Path,
    replay: Option<&std::path::Path>,
) -> Result<(), String> {
    use crate::fuzz::{TARGETS, find_target, run_target, target_names};
    let unknown = || {
        format!(
            "unknown fuzz target '{target}' (targets: all, {})",
            target_names().join(", ")
        )
    };
    if let Some(p) = replay {
        let t = find_target(target).ok_or_else(unknown)?;
        let bytes = std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()))?;
        let outcome = crate::fuzz::replay(t, &bytes)?;
        println!("{}: {} bytes, {outcome:?}", t.name, bytes.len());
        return Ok(());
    }
    let chosen: Vec<&crate::fuzz::Target> = if target == "all" {
        TARGETS.iter().collect()
    } else {
        vec![find_target(target).ok_or_else(unknown)?]
    };
    if !crate::fuzz::allocation_tracked() {
        println!("(allocation sizes not tracked: TrackingAlloc is not the global allocator)");
    }
    let mut findings = 0u64;
    for t in chosen {
        let r = run_target(t, inputs, seed, save);
        println!("{}", r.line());
        if let Some(m) = &r.first_panic {
            println!("  first panic: {m}");
        }
        for p in r.saved.iter().chain(&r.big_alloc_saved) {
            println!("  input saved: {}", p.display());
        }
        if let Some(p) = &r.slowest_saved {
            println!("  slowest input saved: {}", p.display());
        }
        for e in &r.errors {
            println!("  error: {e}");
        }
        if !r.clean() {
            findings += 1;
        }
    }
    if findings > 0 {
        return Err(format!(
            "{findings} target(s) panicked, hung or over-allocated; inputs in {} (replay with --replay FILE)",
            save.display()
        ));
    }
    Ok(())
}
