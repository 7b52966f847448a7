//! The trimmed clip (`video::clip`): exactly the frames between the in and
//! out points, the velocity strip and the moving cursor burned in, opened
//! by ffprobe (when installed), MP4 through ffmpeg, and the command line.

mod common;

use poolside::protocol::image::RgbImage;
use poolside::run::layout::SIGNALS_FILE;
use poolside::run::store::{RunMeta, RunStatus, Signals, SyncCheck};
use poolside::video::avi::{AviReader, AviWriter};
use poolside::video::clip::{CURSOR_RGB, ClipError, ClipSpec, Strip, export, write_clip};
use std::path::{Path, PathBuf};

const W: usize = 160;
const H: usize = 120;

/// A 12 s run (DAQ from 100 s on the session clock, velocity 1.8 m/s with a
/// 1.5 Hz swing) with 200 frames at 50 fps whose red level is their index,
/// stamped with jitter, and an LED sync offset of +30 ms.
fn run_with_video(root: &Path) -> (PathBuf, Vec<f64>) {
    let dir = root.join("2026-01-01_s").join("R-clip");
    std::fs::create_dir_all(&dir).unwrap();
    let n = 12_000;
    let t: Vec<f64> = (0..n).map(|i| 100.0 + i as f64 * 1e-3).collect();
    let vel: Vec<f64> = t
        .iter()
        .map(|&x| 1.8 + 0.1 * (2.0 * std::f64::consts::PI * 1.5 * x).sin())
        .collect();
    let sig = Signals {
        line_m: vec![0.0; n],
        distance_m: vec![0.0; n],
        velocity_m_s: vel,
        force_n: [vec![10.0; n], vec![10.0; n], vec![10.0; n]],
        force_total_n: vec![30.0; n],
        led: vec![false; n],
        t_s: t,
    };
    sig.write(&dir.join(SIGNALS_FILE)).unwrap();
    let meta = RunMeta {
        run_id: "R-clip".into(),
        athlete_id: "A1".into(),
        session: "2026-01-01_s".into(),
        status: RunStatus::Complete,
        duration_s: 12.0,
        sync: SyncCheck {
            verified: true,
            reason: String::new(),
            offset_mean_ms: Some(30.0),
            offset_sd_ms: Some(0.5),
            edges_used: 8,
        },
        ..Default::default()
    };
    meta.save(&dir).unwrap();
    let mut w = AviWriter::create(&dir.join("video.avi"), W as u32, H as u32, 50, 1).unwrap();
    let mut csv = String::from("frame,camera_index,t_s\n");
    let mut stamps = Vec::new();
    for i in 0..200usize {
        let t = 100.0 + i as f64 * 0.02 + if i % 3 == 0 { 0.004 } else { 0.0 };
        let mut img = RgbImage::new(W, H);
        for y in 0..H {
            for x in 0..W {
                img.set(x, y, [i as u8, 40, 40]);
            }
        }
        w.push(&img.encode_jpeg(90).unwrap()).unwrap();
        csv.push_str(&format!("{i},{i},{t:.6}\n"));
        stamps.push(t);
    }
    w.finish().unwrap();
    std::fs::write(dir.join("video_frames.csv"), csv).unwrap();
    (dir, stamps)
}

/// Columns of the strip where the cursor's yellow shows.
fn cursor_columns(img: &RgbImage) -> Vec<usize> {
    let (x0, _, x1, y1) = Strip::rect(img.width, img.height);
    // Low in the band, under the text.
    let ymid = (y1 - 3) as usize;
    (x0 as usize..x1 as usize)
        .filter(|&x| {
            let p = img.get(x, ymid);
            // JPEG keeps a saturated 1–2 px line within ~40 levels.
            (p[0] as i32 - CURSOR_RGB[0] as i32).abs() < 50
                && (p[1] as i32 - CURSOR_RGB[1] as i32).abs() < 50
                && p[2] < 110
        })
        .collect()
}

fn ffprobe_frames(path: &Path) -> Option<(usize, String)> {
    let out = std::process::Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=codec_name,nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(path)
        .output()
        .ok()?;
    assert!(
        out.status.success(),
        "ffprobe failed on {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let mut f = s.split(',');
    let codec = f.next()?.to_string();
    Some((f.next()?.trim().parse().ok()?, codec))
}

#[test]
fn the_clip_holds_exactly_the_frames_between_in_and_out_with_the_strip() {
    let root = common::scratch("clip");
    let (dir, stamps) = run_with_video(&root);
    // Times from the run's start (its first DAQ sample, 100 s), after the
    // LED offset: stamp − 0.030 − 100.
    let times: Vec<f64> = stamps.iter().map(|t| t - 0.030 - 100.0).collect();
    let (in_s, out_s) = (1.0, 2.0);
    let want: Vec<usize> = (0..times.len())
        .filter(|&i| times[i] >= in_s && times[i] <= out_s)
        .collect();
    assert!(want.len() > 40, "{want:?}");
    let out = root.join("exports");
    let clip = write_clip(&dir, &out.join("c.avi"), &ClipSpec::new(in_s, out_s)).unwrap();
    assert_eq!(clip.frames, want.len());
    assert_eq!(clip.source_frames, (want[0], *want.last().unwrap()));
    assert!((clip.first_s - times[want[0]]).abs() < 1e-9);
    assert!((clip.last_s - times[*want.last().unwrap()]).abs() < 1e-9);
    // The frame list beside it: first and last stamps.
    let list = std::fs::read_to_string(&clip.frames_csv).unwrap();
    let rows: Vec<&str> = list.lines().collect();
    assert_eq!(rows[0], "clip_frame,source_frame,t_from_start_s");
    assert_eq!(rows.len(), want.len() + 1);
    let last: Vec<&str> = rows.last().unwrap().split(',').collect();
    assert_eq!(last[1], want.last().unwrap().to_string());
    assert!((last[2].parse::<f64>().unwrap() - clip.last_s).abs() < 1e-6);
    // The AVI: the count, the frames themselves (red level = source index;
    // JPEG at quality 85 keeps a flat colour within a few levels).
    let mut r = AviReader::open(&clip.avi).unwrap();
    assert_eq!(r.frame_count(), want.len());
    assert_eq!((r.width, r.height), (W as u32, H as u32));
    assert!((r.fps - 50.0).abs() < 1e-3, "{}", r.fps);
    let mut src = AviReader::open(&dir.join("video.avi")).unwrap();
    let first = r.decode(0).unwrap();
    let last_img = r.decode(want.len() - 1).unwrap();
    for (img, i) in [(&first, want[0]), (&last_img, *want.last().unwrap())] {
        let red = img.get(W / 2, H / 4)[0] as i32;
        assert!((red - i as i32).abs() <= 4, "frame {i}: red {red}");
        // The strip: its pixels differ from the source frame's (darkened
        // band, trace, text, cursor), while above it the frame is the
        // source's.
        let s = src.decode(i).unwrap();
        let (x0, y0, x1, y1) = Strip::rect(W, H);
        let diff = |ya: usize, yb: usize| -> f64 {
            let mut sum = 0.0;
            let mut n = 0.0;
            for y in ya..yb {
                for x in x0 as usize..x1 as usize {
                    let (a, b) = (img.get(x, y), s.get(x, y));
                    sum += (0..3)
                        .map(|c| (a[c] as f64 - b[c] as f64).abs())
                        .sum::<f64>();
                    n += 3.0;
                }
            }
            sum / n
        };
        let (band, above) = (diff(y0 as usize, y1 as usize), diff(0, (y0 - 4) as usize));
        assert!(
            band > 15.0 && above < 3.0,
            "band {band:.1}, above {above:.1}"
        );
    }
    // The cursor moves along the strip: at its left end on the first frame
    // (time = in), near its right end on the last.
    let (c0, c1) = (cursor_columns(&first), cursor_columns(&last_img));
    let (x0, _, x1, _) = Strip::rect(W, H);
    assert!(!c0.is_empty() && !c1.is_empty(), "{c0:?} {c1:?}");
    let span = (x1 - x0) as f64;
    let f0 = (c0[0] as f64 - x0 as f64) / span;
    let f1 = (c1[0] as f64 - x0 as f64) / span;
    let e0 = (clip.first_s - in_s) / (out_s - in_s);
    let e1 = (clip.last_s - in_s) / (out_s - in_s);
    // Within 3 px of where the time puts it (the line is 1 px, JPEG blurs
    // it by a pixel or two).
    assert!(
        (f0 - e0).abs() * span < 3.0,
        "first cursor at {f0:.3}, expected {e0:.3}"
    );
    assert!(
        (f1 - e1).abs() * span < 3.0,
        "last cursor at {f1:.3}, expected {e1:.3}"
    );
    assert!(c1[0] > c0[0] + (span as usize) / 2);
    // ffprobe opens it and counts the same frames.
    match ffprobe_frames(&clip.avi) {
        Some((n, codec)) => {
            assert_eq!(n, want.len());
            assert_eq!(codec, "mjpeg");
        }
        None => println!("skipped the ffprobe check: ffprobe is not installed"),
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn mp4_through_ffmpeg_and_the_errors() {
    let root = common::scratch("clip-mp4");
    let (dir, _) = run_with_video(&root);
    let out = root.join("exports");
    let spec = ClipSpec::new(0.5, 1.0);
    match export(&dir, "R-clip", &out, &spec, true) {
        Ok((clip, Some(mp4))) => {
            assert!(
                mp4.ends_with("R-clip_clip_0.50-1.00s.mp4"),
                "{}",
                mp4.display()
            );
            match ffprobe_frames(&mp4) {
                Some((n, codec)) => {
                    assert_eq!(n, clip.frames);
                    assert_eq!(codec, "h264");
                }
                None => println!("skipped the MP4 probe: ffprobe is not installed"),
            }
        }
        Err(ClipError::NoFfmpeg { avi }) => {
            println!("skipped the MP4 check: ffmpeg is not installed");
            assert!(avi.exists());
        }
        other => panic!("{other:?}"),
    }
    // In after out; a span with no frames says where the video is.
    let e = write_clip(&dir, &out.join("x.avi"), &ClipSpec::new(2.0, 1.0)).unwrap_err();
    assert!(matches!(e, ClipError::BadSpan { .. }), "{e}");
    let e = write_clip(&dir, &out.join("x.avi"), &ClipSpec::new(30.0, 31.0))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no video frame") && e.contains("the video spans"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_command_line_exports_the_saved_in_out() {
    let root = common::scratch("clip-cli");
    let (dir, stamps) = run_with_video(&root);
    // In/out saved with the run (as the feedback screen's I and O do).
    let ann = poolside::run::annotations::Annotations {
        in_s: Some(2.0),
        out_s: Some(2.5),
        ..Default::default()
    };
    ann.write(&dir).unwrap();
    let out = root.join("out");
    let (stdout, _) = common::ok(&[
        "export-clip",
        dir.to_str().unwrap(),
        "--to",
        out.to_str().unwrap(),
    ]);
    let want = stamps
        .iter()
        .map(|t| t - 0.030 - 100.0)
        .filter(|t| (2.0..=2.5).contains(t))
        .count();
    assert!(stdout.starts_with(&format!("{want} frames")), "{stdout}");
    let avi = out.join("R-clip_clip_2.00-2.50s.avi");
    assert!(stdout.contains(avi.to_str().unwrap()), "{stdout}");
    assert_eq!(AviReader::open(&avi).unwrap().frame_count(), want);
    // --in/--out win over the saved points.
    let (stdout, _) = common::ok(&[
        "export-clip",
        dir.to_str().unwrap(),
        "--in",
        "0",
        "--out",
        "0.2",
        "--to",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains("R-clip_clip_0.00-0.20s.avi"), "{stdout}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_drawings_saved_with_the_run_are_on_the_clip() {
    use poolside::run::annotations::{Annotation, Annotations, Shape, Span};
    let root = common::scratch("clip-drawings");
    let (dir, _) = run_with_video(&root);
    let line = |y: f64, span: Option<Span>| Annotation {
        shape: Shape::Line {
            a: [20.0, y],
            b: [140.0, y],
        },
        span,
    };
    // One always shown, one only at 5–6 s (outside the clip).
    let ann = Annotations {
        items: vec![
            line(30.0, None),
            line(
                60.0,
                Some(Span {
                    from_s: 5.0,
                    to_s: 6.0,
                }),
            ),
        ],
        ..Default::default()
    };
    ann.write(&dir).unwrap();
    let clip = write_clip(&dir, &root.join("d.avi"), &ClipSpec::new(1.0, 2.0)).unwrap();
    let img = AviReader::open(&clip.avi).unwrap().decode(0).unwrap();
    let i = clip.source_frames.0 as i32;
    // The line's magenta (255, 60, 200) where it runs (x 100: clear of its
    // label at the middle); JPEG keeps a 2 px line within ~60 levels.
    let p = img.get(110, 30);
    assert!(p[0] > 170 && p[1] < 140 && p[2] > 120, "line pixel {p:?}");
    // The other is not drawn: the source frame there (red = its index).
    let q = img.get(110, 60);
    assert!(
        (q[0] as i32 - i).abs() <= 6 && (q[1] as i32 - 40).abs() <= 6,
        "{q:?}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
