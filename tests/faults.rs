//! Faults on the line and in the process: corruption, a pulled cable, a
//! reconnect, a killed recorder.

mod common;

use crossbeam_channel::bounded;
use poolside::acquisition::daq::{DaqEvent, DaqReader, DaqReaderConfig};
use poolside::acquisition::units::DaqUnits;
use poolside::clock::SessionClock;
use poolside::run::store::{DaqTable, RunMeta, RunStatus};
use poolside::sim::daq::{DaqSimConfig, DaqSimulator};

use std::time::{Duration, Instant};

/// 1 % of bytes corrupted: no panic, every corrupt frame counted as missing,
/// none taken as data, every clean frame kept — compared with the
/// simulator's own record.
#[test]
fn corrupted_bytes_are_counted_and_never_taken_as_data() {
    let sim = DaqSimulator::spawn(DaqSimConfig {
        corrupt_byte_rate: 0.01,
        ..Default::default()
    })
    .unwrap();
    let (tx, rx) = bounded(1 << 16);
    let reader = DaqReader::start(
        DaqReaderConfig {
            port: sim.path().to_path_buf(),
            ..Default::default()
        },
        DaqUnits::default(),
        SessionClock::start(),
        tx,
    )
    .unwrap();
    let mut seqs = Vec::new();
    let end = Instant::now() + Duration::from_secs(8);
    while Instant::now() < end {
        if let Ok(DaqEvent::Sample(s)) = rx.recv_timeout(Duration::from_millis(100)) {
            seqs.push(s.seq);
        }
    }
    let stats = reader.stop();
    while let Ok(e) = rx.try_recv() {
        if let DaqEvent::Sample(s) = e {
            seqs.push(s.seq);
        }
    }
    let rec = sim.record();
    let (first, last) = (seqs[0], *seqs.last().unwrap());
    let corrupted_in_range = rec.corrupted.range(first..=last).count() as u64;
    println!(
        "received {} frames {first}..={last}; simulator corrupted {corrupted_in_range} in that range; reader missing {}, CRC errors {}, bad headers {}",
        seqs.len(),
        stats.missing_frames,
        stats.crc_errors,
        stats.bad_headers
    );
    assert!(corrupted_in_range > 1000, "the fault was not exercised");
    for s in &seqs {
        assert!(
            !rec.corrupted.contains(s),
            "corrupted frame {s} was taken as data"
        );
    }
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "order or duplicates");
    assert_eq!(
        seqs.len() as u64 + corrupted_in_range,
        (last - first + 1) as u64,
        "a clean frame was lost"
    );
    assert_eq!(stats.missing_frames, corrupted_in_range);
    assert!(stats.crc_errors + stats.bad_headers >= corrupted_in_range / 2);
}

/// The cable is pulled at 8 s of a 20 s run: everything up to the cut is
/// saved and the cut is reported in run.json and by inspect.
#[test]
fn disconnect_mid_run_keeps_data_and_reports_the_cut() {
    let root = common::scratch("disconnect");
    let run = common::record(
        &root.join("2026-12-14_d"),
        // A DAQ that dies is a failing exit unless told to continue
        // (tests/plausibility.rs checks the exit without the flag).
        &[
            "--duration",
            "20",
            "--disconnect-after",
            "8",
            "--continue-without-failed-devices",
        ],
    );
    let meta = RunMeta::load(&run).unwrap();
    assert_eq!(meta.status, RunStatus::Complete);
    let daq = meta.daq.as_ref().unwrap();
    let cut = daq.cut.as_ref().expect("the cut is reported");
    assert!(cut.reconnected_at_s.is_none());
    assert!(meta.duration_s > 19.0);
    let t = DaqTable::read(&run.join("daq.csv"), false).unwrap();
    // No gaps before the cut, and data right up to it.
    assert!(
        t.seq.windows(2).all(|w| w[1] == w[0] + 1),
        "gaps before the cut"
    );
    let last = *t.t_s.last().unwrap();
    assert!(
        cut.at_s - last < 0.05,
        "data ends at {last}, cut at {}",
        cut.at_s
    );
    // The simulator pulls the cable 8 s after it starts; the run began after
    // the zero levels, so about 6.5–7 s of the run were recorded.
    assert!(
        last - t.t_s[0] > 6.0,
        "only {} s before the cut",
        last - t.t_s[0]
    );
    let (out, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    assert!(
        out.contains("CUT") && out.contains("did not come back"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// The port comes back: the reader reopens it and the stream resumes.
#[test]
fn reader_reconnects_when_the_port_returns() {
    let root = common::scratch("reconnect");
    let run = common::record(
        &root.join("2026-12-14_r"),
        &[
            "--duration",
            "10",
            "--disconnect-after",
            "4",
            "--reconnect-after",
            "1.5",
        ],
    );
    let meta = RunMeta::load(&run).unwrap();
    let cut = meta
        .daq
        .as_ref()
        .unwrap()
        .cut
        .clone()
        .expect("cut reported");
    let back = cut.reconnected_at_s.expect("reconnected");
    assert!(back > cut.at_s + 1.0);
    let t = DaqTable::read(&run.join("daq.csv"), false).unwrap();
    let after = t.t_s.iter().filter(|&&x| x > back).count();
    assert!(after > 2000, "{after} samples after the reconnect");
    let outages = meta.daq.as_ref().unwrap().reader.missing_in_outages;
    let (out, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    assert!(out.contains("reconnected at"), "{out}");
    println!(
        "cut at {:.3} s, back at {back:.3} s, {after} samples after, {outages} frames lost in the outage",
        cut.at_s
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// SIGKILL at 5 s: the run opens, is marked recovered and holds ≥ 4.9 s.
#[test]
fn killed_recorder_leaves_a_recoverable_run() {
    let root = common::scratch("sigkill");
    let session = root.join("2026-12-14_k");
    let mut rec = common::Recorder::start(&session, &["--duration", "20"]);
    let run = rec.run.clone();
    std::thread::sleep(Duration::from_millis(5000));
    rec.child.kill().unwrap(); // SIGKILL on Unix
    rec.wait();
    let (out, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    assert!(out.contains("RECOVERED"), "{out}");
    let meta = RunMeta::load(&run).unwrap();
    assert_eq!(meta.status, RunStatus::Recovered);
    let t = DaqTable::read(&run.join("daq.csv"), true).unwrap();
    let span = t.t_s.last().unwrap() - t.t_s[0];
    println!("recovered {} samples spanning {span:.3} s", t.len());
    assert!(span >= 4.9, "only {span} s recovered");
    // Opening again keeps it recovered, not re-recovered.
    let (out, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    assert!(
        out.contains("recovered (the recording was cut short)"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// SIGTERM and then SIGINT (Ctrl-C) to a recording `poolside record` (a
/// real signal to a real child process): the run is finished as Stop
/// finishes it — complete, every stream closed, its data up to the signal
/// kept — marked cut by the signal (run.json and inspect), and the exit
/// code is not zero.
#[test]
fn a_stop_signal_finishes_the_run_and_marks_it_cut() {
    for (sig, name) in [(libc::SIGTERM, "SIGTERM"), (libc::SIGINT, "SIGINT")] {
        let root = common::scratch(&format!("signal-{name}"));
        let session = root.join("2026-12-18_s");
        let rec = common::Recorder::start(&session, &["--duration", "30"]);
        let run = rec.run.clone();
        std::thread::sleep(Duration::from_millis(3000));
        let sent = Instant::now();
        assert_eq!(unsafe { libc::kill(rec.child.id() as i32, sig) }, 0);
        let (status, stderr) = rec.wait();
        let took = sent.elapsed().as_secs_f64();
        println!("{name}: exit {status:?} after {took:.2} s\n{stderr}");
        assert!(!status.success(), "{name}: exit {status:?}");
        assert_eq!(status.code(), Some(1), "{name}: a clean error exit");
        assert!(stderr.contains(name), "{stderr}");
        let meta = RunMeta::load(&run).unwrap();
        assert_eq!(meta.status, RunStatus::Complete, "{name}");
        let cut = meta.cut.as_ref().expect("the cut is in run.json");
        assert_eq!(cut.reason, format!("signal: {name}"));
        assert!(cut.at_s > 2.0 && cut.at_s < 10.0, "{cut:?}");
        let t = DaqTable::read(&run.join("daq.csv"), false).unwrap();
        let span = t.t_s.last().unwrap() - t.t_s[0];
        assert!(span > 2.0, "{name}: only {span} s kept");
        assert!(
            meta.video.as_ref().is_some_and(|v| v.frames > 50),
            "{name}: {:?}",
            meta.video
        );
        let (out, _) = common::ok(&["inspect", run.to_str().unwrap()]);
        assert!(out.contains(&format!("signal: {name}")), "{out}");
        let _ = std::fs::remove_dir_all(&root);
    }
}

/// Hostile numeric options (issue 13): NaN, infinities, 1e308, absurd
/// frame sizes. Each is refused before any work, in words that name the
/// option and its range (clap's exit code 2) — no panic (101), no hang
/// (each command gets 20 s), no allocation from the value.
#[test]
fn hostile_numeric_options_are_refused_in_words() {
    let root = common::scratch("hostile");
    let session = root.join("2026-12-18_h");
    let s = session.to_str().unwrap();
    let rec = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["record", "--simulate", "--athlete", "H", "--session", s]
            .iter()
            .map(|x| x.to_string())
            .collect();
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (rec(&["--latency-ms", "NaN"]), "--latency-ms"),
        (rec(&["--latency-ms", "1e308"]), "--latency-ms"),
        (rec(&["--zero-s", "1e308"]), "--zero-s"),
        (rec(&["--zero-s", "1e9"]), "--zero-s"),
        (rec(&["--clock-offset", "1e308"]), "--clock-offset"),
        (rec(&["--width", "65535", "--height", "65535"]), "--width"),
        (rec(&["--duration", "NaN"]), "--duration"),
        (rec(&["--duration", "inf"]), "--duration"),
        (rec(&["--fps", "0"]), "--fps"),
        (rec(&["--drift-ppm=-998004"]), "--drift-ppm"),
        (rec(&["--rate", "0"]), "--rate"),
        (
            [
                "calibrate",
                "--simulate",
                "--session",
                s,
                "--record-s",
                "1e308",
            ]
            .iter()
            .map(|x| x.to_string())
            .collect(),
            "--record-s",
        ),
        (
            ["bench", "daq", "--seconds", "NaN"]
                .iter()
                .map(|x| x.to_string())
                .collect(),
            "--seconds",
        ),
        (
            ["sim", "shimmer", "--stand-s", "1e308"]
                .iter()
                .map(|x| x.to_string())
                .collect(),
            "--stand-s",
        ),
    ];
    for (args, option) in &cases {
        let mut child = std::process::Command::new(common::bin())
            .args(args)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        let status = loop {
            if let Some(st) = child.try_wait().unwrap() {
                break st;
            }
            if t0.elapsed() > Duration::from_secs(20) {
                let _ = child.kill();
                panic!("{args:?} hung");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(status.code(), Some(2), "{args:?}: {status:?}\n{err}");
        assert!(err.contains(option), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// SIGKILL at 5.5 s of a 5 fps recording (issue 13, point 2): the streams
/// are flushed by time, so the video file holds the frames its frame list
/// names (before: a 1 MiB buffer, 0 bytes of video for 23 listed frames),
/// and the DAQ file runs to within 0.1 s of the frame list's last frame.
/// Counted on the raw files, before any recovery touches them.
#[test]
fn a_crash_loses_at_most_a_tenth_of_a_second_of_any_stream() {
    let root = common::scratch("sigkill-fps5");
    let session = root.join("2026-12-18_k5");
    let mut rec = common::Recorder::start(&session, &["--duration", "20", "--fps", "5"]);
    let run = rec.run.clone();
    std::thread::sleep(Duration::from_millis(5500));
    rec.child.kill().unwrap();
    rec.wait();
    let avi = std::fs::read(run.join("video.avi")).unwrap_or_default();
    let chunks = avi.windows(4).filter(|w| *w == b"00dc").count();
    let rows: Vec<String> = std::fs::read_to_string(run.join("video_frames.csv"))
        .unwrap_or_default()
        .lines()
        .skip(1)
        .map(str::to_string)
        .collect();
    println!(
        "video.avi {} bytes, {chunks} frame chunks; {} frame rows",
        avi.len(),
        rows.len()
    );
    assert!(rows.len() >= 15, "only {} frames listed", rows.len());
    // A frame and its row are flushed together; one may be in flight.
    assert!(
        chunks + 1 >= rows.len(),
        "{chunks} frames in the video for {} listed",
        rows.len()
    );
    let last_frame_s: f64 = rows
        .last()
        .and_then(|r| r.split(',').nth(2)?.trim().parse().ok())
        .unwrap();
    let t = DaqTable::read(&run.join("daq.csv"), true).unwrap();
    let last_daq_s = *t.t_s.last().unwrap();
    println!("last DAQ sample {last_daq_s:.3} s, last frame {last_frame_s:.3} s");
    assert!(
        last_daq_s > last_frame_s - 0.1,
        "DAQ ends at {last_daq_s}, frames at {last_frame_s}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// An ESC sequence in a description (issue 13, "smaller defects") is kept
/// in run.json as typed but `inspect` shows it escaped: it cannot clear or
/// drive the terminal.
#[test]
fn inspect_output_cannot_drive_the_terminal() {
    let root = common::scratch("terminal");
    let hostile = "UUS \u{1b}[2J\u{1b}[H\u{7} trial";
    let run = common::record(
        &root.join("2026-12-18_t"),
        &["--duration", "1", "--description", hostile, "--no-camera"],
    );
    assert_eq!(RunMeta::load(&run).unwrap().description, hostile);
    let (out, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    assert!(
        !out.chars().any(|c| c.is_control() && c != '\n'),
        "control characters reached the terminal: {out:?}"
    );
    assert!(out.contains("UUS \\x1b[2J\\x1b[H\\x07 trial"), "{out}");
    let _ = std::fs::remove_dir_all(&root);
}
