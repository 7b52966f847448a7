//! Issue 13, points 2, 4 and 6: a run killed mid-recording and then damaged
//! (4 KiB of NULs inside daq.csv, as power loss leaves) is recovered whole —
//! every good DAQ line, the four IMU files, the video with its index
//! written back so that ffmpeg opens it, the camera's latency calibration —
//! and `inspect` and `solve` tell the truth about complete runs whose files
//! were deleted, emptied or cut afterwards.

mod common;

use poolside::run::store::RunMeta;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// Lines of `daq.csv` a reader can still use: 21 fields, no NUL, ended by
/// a newline; the header excluded.
fn good_daq_lines(bytes: &[u8]) -> usize {
    let ends_whole = bytes.last() == Some(&b'\n');
    let lines: Vec<&[u8]> = bytes.split(|&b| b == b'\n').collect();
    let n = lines.len();
    lines
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(i, l)| {
            // The piece after the last newline is not a whole line.
            (*i + 1 < n || ends_whole)
                && !l.is_empty()
                && !l.contains(&0)
                && l.split(|&b| b == b',').count() == 21
        })
        .count()
}

fn ffprobe_frames(path: &Path) -> u64 {
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(path)
        .output()
        .expect("ffprobe runs");
    let text = String::from_utf8_lossy(&out.stdout);
    text.trim()
        .parse()
        .unwrap_or_else(|_| panic!("ffprobe could not count the frames: {text}"))
}

#[test]
fn a_killed_and_damaged_run_is_recovered_whole() {
    let root = common::scratch("recover-whole");
    let session = root.join("2026-12-18_recover");
    let mut rec = common::Recorder::start(&session, &["--duration", "30", "--sim-imus"]);
    let run = rec.run.clone();
    // Past the IMUs' start and a few seconds of swimming.
    std::thread::sleep(Duration::from_millis(7000));
    rec.child.kill().unwrap();
    rec.wait();
    let before = RunMeta::load(&run).unwrap();
    let camera = before
        .video
        .clone()
        .expect("the camera is in run.json from the start");
    assert!(!camera.source.is_empty(), "{camera:?}");

    // Power loss inside the file: 4 KiB of NULs across several lines.
    let daq = run.join("daq.csv");
    let mut bytes = std::fs::read(&daq).unwrap();
    let at = bytes.len() / 2;
    bytes[at..at + 4096].fill(0);
    std::fs::write(&daq, &bytes).unwrap();
    let good = good_daq_lines(&bytes);
    assert!(good > 3000, "only {good} good lines to recover");

    let out = common::poolside(&["inspect", run.to_str().unwrap()]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    println!("{stdout}{stderr}");
    assert!(out.status.success(), "{stderr}");
    assert!(
        !out.stdout.contains(&0) && !out.stderr.contains(&0),
        "NUL bytes reached the terminal"
    );
    assert!(stdout.contains("RECOVERED now"), "{stdout}");
    assert!(stdout.contains("lines of daq.csv"), "{stdout}");

    let m = RunMeta::load(&run).unwrap();
    let r = m.recovery.as_ref().expect("recovery recorded");
    assert_eq!(r.samples as usize, good, "good DAQ lines lost");
    assert!(r.damaged_lines.count >= 1, "{r:?}");
    assert!(
        r.damaged_lines.first.iter().all(|l| !l.contains('\0')),
        "{r:?}"
    );

    // The IMUs: imu.json rebuilt from the four files, none of their rows lost.
    let imu = poolside::run::imu::ImuSummary::load(&run).expect("imu.json rebuilt");
    assert_eq!(imu.sensors.len(), 4, "{imu:?}");
    for s in &imu.sensors {
        let rows = std::fs::read_to_string(run.join(&s.file))
            .unwrap()
            .split('\n')
            .skip(1)
            .filter(|l| !l.is_empty())
            .count() as u64;
        assert!(
            s.samples + 1 >= rows && s.samples > 1000,
            "{s:?}: {rows} rows"
        );
        assert!(s.refit.is_some(), "{s:?}");
    }
    assert!(r.imu.is_some(), "{r:?}");

    // The video: what only the camera knew survives; the index is written
    // back so that any player opens the file; a crash costs < 100 ms.
    let v = m.video.as_ref().unwrap();
    assert_eq!(v.source, camera.source);
    assert_eq!(v.latency_calibration_ms, camera.latency_calibration_ms);
    assert!(v.index_written, "{v:?}");
    // A loaded machine drops frames (counted): some must be there.
    assert!(v.frames_in_file > 50, "{v:?}");
    assert!(
        v.frames_in_file.abs_diff(v.frames_listed) <= 5,
        "video and frame list differ by more than 100 ms at 50 fps: {v:?}"
    );
    assert!(stdout.contains("index written into the file"), "{stdout}");
    if common::have_ffprobe("a_killed_and_damaged_run_is_recovered_whole") {
        assert_eq!(
            ffprobe_frames(&run.join("video.avi")),
            v.frames_in_file,
            "ffprobe reads another count"
        );
    }
    // Opened again: recovered, not recovered twice, nothing damaged.
    let (again, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    assert!(
        again.contains("recovered (the recording was cut short)"),
        "{again}"
    );
    assert!(!again.contains("DAMAGED"), "{again}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn inspect_and_solve_tell_the_truth_about_damaged_complete_runs() {
    let root = common::scratch("damaged-complete");
    let session = root.join("2026-12-18_damage");
    let run = common::record(&session, &["--duration", "4", "--zero-s", "0.3"]);
    let (clean, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    assert!(!clean.contains("DAMAGED"), "{clean}");

    let copy = |name: &str| {
        let d = root.join(name);
        std::fs::create_dir_all(&d).unwrap();
        for e in std::fs::read_dir(&run).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), d.join(e.file_name())).unwrap();
        }
        d
    };
    let damaged = |d: &Path, expect: &str| {
        let out = common::poolside(&["inspect", d.to_str().unwrap()]);
        let s = String::from_utf8_lossy(&out.stdout);
        assert!(!out.status.success(), "a damaged run passed inspect:\n{s}");
        assert!(s.contains("but DAMAGED"), "{s}");
        assert!(s.contains(expect), "expected '{expect}' in:\n{s}");
    };

    let no_daq = copy("no-daq");
    std::fs::remove_file(no_daq.join("daq.csv")).unwrap();
    damaged(&no_daq, "daq.csv is missing");

    let empty_video = copy("empty-video");
    std::fs::write(empty_video.join("video.avi"), b"").unwrap();
    damaged(&empty_video, "video.avi is empty");

    let cut_list = copy("cut-list");
    let list = std::fs::read_to_string(cut_list.join("video_frames.csv")).unwrap();
    let first: Vec<&str> = list.lines().take(100).collect();
    std::fs::write(cut_list.join("video_frames.csv"), first.join("\n") + "\n").unwrap();
    damaged(&cut_list, "video_frames.csv lists 99 frames");
    // solve refuses frame times that do not match the video.
    let out = common::poolside(&["solve", cut_list.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "solve used a cut frame list");
    assert!(err.contains("lists 99"), "{err}");
    let _ = std::fs::remove_dir_all(&root);
}

/// A camera that cannot keep up (issue 13: 2283 of 2470 frames dropped,
/// exit 0, no warning, sync "verified" at 4.82 ± 13.69 ms): the run says
/// so, `record` prints it, and sync is not claimed from gappy video.
#[test]
fn an_overloaded_camera_is_a_warning_and_no_sync_claim() {
    let root = common::scratch("overload");
    let session = root.join("2026-12-18_overload");
    let (run, err) = common::record_with_stderr(
        &session,
        &[
            "--duration",
            "5",
            "--zero-s",
            "0.3",
            "--frame-drop-rate",
            "0.6",
        ],
    );
    let m = RunMeta::load(&run).unwrap();
    println!("{:?}\n{}", m.warnings, m.sync.reason);
    assert!(
        m.warnings.iter().any(|w| w.contains("the camera dropped")),
        "{:?}",
        m.warnings
    );
    assert!(err.contains("warning: the camera dropped"), "{err}");
    assert!(!m.sync.verified, "{:?}", m.sync);
    assert!(m.sync.reason.contains("dropped"), "{}", m.sync.reason);
    let _ = std::fs::remove_dir_all(&root);
}
