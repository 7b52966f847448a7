//! Camera, video files and the LED check on sync, through the synthetic
//! camera and the real recorder.

mod common;

use poolside::run::store::{RunMeta, read_video_frames};
use poolside::video::avi::AviReader;

/// The recordings here run one at a time: five synthetic cameras rendering
/// at 50 fps together starve each other on two cores and drop frames, which
/// makes the LED check refuse to time edges.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn offset_ms(run: &std::path::Path) -> (f64, usize) {
    let m = RunMeta::load(run).unwrap();
    assert!(m.sync.verified, "{:?}", m.sync);
    (m.sync.offset_mean_ms.unwrap(), m.sync.edges_used)
}

/// 20 s at 50 fps: ffprobe opens the file with 1000 ± 1 frames at 50/1,
/// every frame has a timestamp, inspect prints frames, drops and the offset.
#[test]
fn video_opens_in_ffprobe_with_every_frame_stamped() {
    if !common::have_ffprobe("video_opens_in_ffprobe_with_every_frame_stamped") {
        return;
    }
    let _one = one_at_a_time();
    let root = common::scratch("video20");
    let run = common::record(&root.join("2026-12-14_v"), &["--duration", "20"]);
    let avi = run.join("video.avi");
    let out = std::process::Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
        ])
        .args([
            "stream=nb_read_frames,r_frame_rate,codec_name,width,height",
            "-of",
            "default=nw=1",
        ])
        .arg(&avi)
        .output()
        .expect("ffprobe runs");
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("codec_name=mjpeg") && text.contains("r_frame_rate=50/1"),
        "{text}"
    );
    let n: i64 = text
        .lines()
        .find_map(|l| l.strip_prefix("nb_read_frames="))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!((n - 1000).abs() <= 1, "{n} frames");
    let stamps = read_video_frames(&run.join("video_frames.csv"), false).unwrap();
    assert_eq!(stamps.len() as i64, n, "a timestamp per frame");
    assert_eq!(AviReader::open(&avi).unwrap().frame_count() as i64, n);
    let (out, _) = common::ok(&["inspect", run.to_str().unwrap()]);
    assert!(
        out.contains("frames        1000")
            || out.contains("frames        999")
            || out.contains("frames        1001"),
        "{out}"
    );
    assert!(
        out.contains("dropped") && out.contains("LED offset"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// 37 ms latency, 8 random flashes: within 3 ms at 50 fps (with blur and
/// noise), within 6 ms at 25 fps.
#[test]
fn led_offset_matches_the_capture_latency() {
    let _one = one_at_a_time();
    let root = common::scratch("ledsync");
    let s = root.join("2026-12-14_l");
    let r50 = common::record(
        &s,
        &[
            "--duration",
            "12",
            "--latency-ms",
            "37",
            "--blur",
            "--noise",
            "3",
            "--seed",
            "4",
        ],
    );
    let (o50, e50) = offset_ms(&r50);
    let r25 = common::record(
        &s,
        &[
            "--duration",
            "12",
            "--latency-ms",
            "37",
            "--fps",
            "25",
            "--seed",
            "5",
        ],
    );
    let (o25, e25) = offset_ms(&r25);
    println!("50 fps: offset {o50:.2} ms from {e50} edges; 25 fps: {o25:.2} ms from {e25} edges");
    assert!(e50 >= 12 && e25 >= 12);
    assert!((o50 - 37.0).abs() <= 3.0, "{o50}");
    assert!((o25 - 37.0).abs() <= 6.0, "{o25}");
    let _ = std::fs::remove_dir_all(&root);
}

/// A hidden LED or no flashes: saved, flagged, with the reason.
#[test]
fn sync_not_verified_is_flagged_with_a_reason() {
    let _one = one_at_a_time();
    let root = common::scratch("nosync");
    let s = root.join("2026-12-14_n");
    let hidden = common::record(&s, &["--duration", "6", "--hide-led"]);
    let m = RunMeta::load(&hidden).unwrap();
    assert!(!m.sync.verified);
    assert!(
        m.sync.reason.starts_with("sync not verified") && m.sync.reason.contains("not found"),
        "{}",
        m.sync.reason
    );
    assert!(m.daq.as_ref().unwrap().samples > 5000, "the run is saved");
    let none = common::record(&s, &["--duration", "4", "--led-flashes", "0"]);
    let m = RunMeta::load(&none).unwrap();
    assert!(!m.sync.verified);
    assert!(
        m.sync.reason.contains("no LED flashes"),
        "{}",
        m.sync.reason
    );
    let (out, _) = common::ok(&["inspect", none.to_str().unwrap()]);
    assert!(out.contains("sync not verified"), "{out}");
    let _ = std::fs::remove_dir_all(&root);
}

/// No camera device: one line says so; the DAQ is recorded anyway.
#[test]
fn missing_camera_is_one_line_and_the_run_goes_on() {
    let _one = one_at_a_time();
    let root = common::scratch("nocam");
    let s = root.join("2026-12-14_c");
    let out = common::poolside(&[
        "record",
        "--simulate",
        "--camera",
        "9",
        "--duration",
        "3",
        "--athlete",
        "A1",
        "--session",
        s.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("camera:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    println!("{}", lines[0]);
    let run = std::path::PathBuf::from(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .last()
            .unwrap()
            .trim(),
    );
    let m = RunMeta::load(&run).unwrap();
    assert!(m.daq.as_ref().unwrap().samples > 2500);
    assert!(!run.join("video.avi").exists());
    let _ = std::fs::remove_dir_all(&root);
}

/// Playback times carry the LED correction; the fields of a frame split.
#[test]
fn playback_times_are_corrected_and_frames_split_into_fields() {
    let _one = one_at_a_time();
    let root = common::scratch("playback");
    let run = common::record(
        &root.join("2026-12-14_p"),
        &["--duration", "4", "--interlace", "--fps", "25"],
    );
    let m = RunMeta::load(&run).unwrap();
    let stamps = read_video_frames(&run.join("video_frames.csv"), false).unwrap();
    let t = poolside::run::store::video_playback_times(&run, &m).unwrap();
    assert_eq!(t.len(), stamps.len());
    if m.sync.verified {
        let off = m.sync.offset_mean_ms.unwrap() * 1e-3;
        assert!((stamps[0].2 - t[0] - off).abs() < 1e-9);
        assert!((off - 0.037).abs() < 0.006, "{off}");
    }
    let mut r = AviReader::open(&run.join("video.avi")).unwrap();
    let [even, odd] = r.decode_fields(3).unwrap();
    assert_eq!((even.width, even.height), (640, 480));
    assert_ne!(
        even.data, odd.data,
        "the two fields were exposed at different times"
    );
    // A malformed frame list is an error naming the line.
    std::fs::write(
        run.join("video_frames.csv"),
        "frame,camera_index,t_s\n0,0,1.0\nx,y\n1,1,1.04\n",
    )
    .unwrap();
    let e = read_video_frames(&run.join("video_frames.csv"), true)
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 3"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}
