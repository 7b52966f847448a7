//! Marker tracking and joint kinematics on the virtual swimmer's t1 preset,
#![allow(clippy::needless_range_loop, clippy::useless_vec)]
//! filmed as the synthetic camera does: 640×480, 50 fps, motion blur (the
//! sensor integrating over a 1/50 s exposure), sensor noise 2, JPEG 85.
//! Truth is the swimmer's pose at mid-exposure through the camera's own
//! projection (`view_at`/`to_px`): a smear's centroid is the marker's mean
//! position over the exposure, which differs from that by T²/24 times its
//! acceleration (≤ 0.3 px for the toe).

use poolside::bench::render_exposure;
use poolside::body::Joint;
use poolside::body::MARKED;
use poolside::body::points::LOW_CONFIDENCE;
use poolside::model::body::BodyModel;
use poolside::model::chain::{SolveInput, SolveSettings, VelocityInput, solve_chain};
use poolside::model::kinematics::JointSeries;
use poolside::protocol::image::RgbImage;
use poolside::rng::Rng;
use poolside::sim::render::{RenderSettings, view_at};
use poolside::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
use poolside::video::tracking::{TrackerSettings, detect, track, track_with_times};

const FPS: f64 = 50.0;
const T0: f64 = 0.7;

struct Filmed {
    sw: VirtualSwimmer,
    rs: RenderSettings,
    t_mid: Vec<f64>,
    tracked: poolside::video::tracking::TrackResult,
}

fn film(frames: usize, seed: u64) -> Filmed {
    let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, seed));
    let rs = RenderSettings {
        motion_blur: true,
        noise_sd: 2.0,
        ..Default::default()
    };
    let mut rng = Rng::new(seed ^ 0xF11);
    let (mut img, mut scratch) = (RgbImage::new(rs.width, rs.height), Default::default());
    let ts = TrackerSettings::default();
    let mut dets = Vec::new();
    let mut t_mid = Vec::new();
    for k in 0..frames {
        let end = T0 + (k + 1) as f64 / FPS;
        let mid = render_exposure(&sw, end, FPS, &rs, &mut rng, &mut scratch, &mut img);
        let jpeg = img.encode_jpeg(85).unwrap();
        let decoded = RgbImage::decode_jpeg(&jpeg).unwrap();
        dets.push(detect(&decoded, &ts));
        t_mid.push(mid);
    }
    let tracked = track(&dets, &ts);
    Filmed {
        sw,
        rs,
        t_mid,
        tracked,
    }
}

/// Acceptance (b): marker RMS ≤ 2 px, joint angles ≤ 2° RMS, kick
/// frequency within 1 % and St within 3 % of truth. The t1 toe moves up to
/// 23 px a frame (three marker diameters, so its smear peaks at a third of
/// the marker's darkness) and the hip cluster's markers, 11 px apart, merge
/// under blur. The worst single point may be a coasted (flagged) one, hence
/// its looser bound; at most 1 % of points may be flagged.
#[test]
fn tracked_markers_joint_angles_kicks_and_strouhal_match_truth() {
    let f = film(200, 1);
    let (sw, rs) = (&f.sw, &f.rs);
    // (b) marker RMS error against truth.
    let mut se = vec![0.0; 10];
    let mut worst: f64 = 0.0;
    let mut low = 0;
    for (k, fr) in f.tracked.frames.iter().enumerate() {
        let t = f.t_mid[k];
        let v = view_at(sw, t, rs);
        let pose = sw.pose(t);
        for l in MARKED {
            let p = v.to_px(pose.get(l), rs);
            let q = fr.points[l.index()];
            let e2 = (p[0] - q.px[0]).powi(2) + (p[1] - q.px[1]).powi(2);
            se[l.index()] += e2;
            worst = worst.max(e2.sqrt());
            if q.confidence < LOW_CONFIDENCE {
                low += 1;
            }
            if std::env::var("TRACK_DEBUG").is_ok()
                && (e2.sqrt() > 2.0 || q.confidence < LOW_CONFIDENCE)
            {
                println!(
                    "  frame {k} {:?} err {:.2} conf {:.2} predicted {}",
                    l,
                    e2.sqrt(),
                    q.confidence,
                    q.predicted
                );
            }
        }
    }
    let n = f.tracked.frames.len() as f64;
    let total = (se.iter().sum::<f64>() / (n * MARKED.len() as f64)).sqrt();
    println!("marker RMS error {total:.3} px (worst {worst:.2} px), low-confidence points {low}");
    for l in MARKED {
        println!("  {:<13} {:.3} px", l.name(), (se[l.index()] / n).sqrt());
    }
    assert!(total <= 2.0, "RMS {total} px");
    assert!(worst < 6.0, "worst {worst} px");
    assert!(
        low as f64 <= 0.01 * n * MARKED.len() as f64,
        "{low} flagged"
    );

    // Joint angles from the tracked points (raw and 6 Hz), against truth.
    let px = f.tracked.to_point_series(&f.t_mid);
    let body = BodyModel::default_model();
    let scale = px
        .scale_from_height(sw.params.height_m, body.toe_to_shoulder_over_stature)
        .unwrap();
    println!(
        "scale from height {scale:.3} px/m (camera: {:.3})",
        rs.width as f64 / rs.view_width_m
    );
    let mut m = px.to_metres(Some(scale)).unwrap();
    m.fill_gaps(5, body.elbow_ratio).unwrap();
    let raw = JointSeries::from_points(&m).unwrap();
    let filt = raw
        .filtered(&poolside::model::kinematics::AngleFilter::Butterworth { cutoff_hz: 6.0 })
        .unwrap();
    let wrap = |d: f64| {
        (d + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
    };
    for j in Joint::ALL {
        let (mut e_raw, mut e_f) = (0.0, 0.0);
        // Interior frames for the filtered series (edge transients aside).
        let mut nf = 0.0;
        for k in 0..raw.t_s.len() {
            let truth = sw.joint_angles(raw.t_s[k]).get(j);
            e_raw += wrap(raw.angles[k].get(j) - truth).powi(2);
            if k >= 10 && k + 10 < raw.t_s.len() {
                e_f += wrap(filt.angles[k].get(j) - truth).powi(2);
                nf += 1.0;
            }
        }
        let r = (e_raw / raw.t_s.len() as f64).sqrt().to_degrees();
        let rf = (e_f / nf).sqrt().to_degrees();
        println!("  {:<13} raw {r:.3}°, 6 Hz Butterworth {rf:.3}°", j.name());
        assert!(r <= 2.0, "{j:?}: {r}°");
        assert!(rf <= 2.0, "{j:?} filtered: {rf}°");
    }

    // Kick frequency and Strouhal number through the solver chain.
    let vt: Vec<f64> = (0..5000).map(|i| T0 - 0.1 + i as f64 * 1e-3).collect();
    let vv: Vec<f64> = vt.iter().map(|&t| sw.velocity_m_s(t)).collect();
    let input = SolveInput {
        kinematics: px,
        velocity: VelocityInput::Series { t_s: vt, v_m_s: vv },
        height_m: sw.params.height_m,
        mass_kg: Some(sw.params.mass_kg),
        body,
        settings: SolveSettings::default(),
        source: "test".into(),
        notes: vec![],
        extra: vec![],
    };
    let out = solve_chain(&input).unwrap();
    assert_eq!(
        out.quality.thrust_verdict,
        poolside::model::quality::Verdict::Valid,
        "{:?}",
        out.quality.reasons
    );
    let fk = out.kick_frequency_hz.unwrap();
    let (a, b) = (
        out.kicks[0].kick.start_s,
        out.kicks.last().unwrap().kick.end_s,
    );
    let v_true = (sw.distance_m(b) - sw.distance_m(a)) / (b - a);
    let st_true = sw.kick_amplitude_m() * sw.params.kick_frequency_hz / v_true;
    let st = out.strouhal.unwrap();
    let ef = fk / sw.params.kick_frequency_hz - 1.0;
    let es = st / st_true - 1.0;
    let ea = out.kick_amplitude_m.unwrap() / sw.kick_amplitude_m() - 1.0;
    println!(
        "kicks {}: f {fk:.4} Hz (error {:+.3} %), A {:.4} m (error {:+.3} %), St {st:.4} vs {st_true:.4} (error {:+.3} %)",
        out.kicks.len(),
        100.0 * ef,
        out.kick_amplitude_m.unwrap(),
        100.0 * ea,
        100.0 * es
    );
    println!(
        "thrust from tracking: mean {:.1} N, peak {:.1} N, foot share {:.3}",
        out.lighthill.mean_thrust_n,
        out.lighthill.peak_thrust_n,
        out.thrust_share("foot").unwrap_or(f64::NAN)
    );
    assert!(ef.abs() < 0.01);
    assert!(es.abs() < 0.03);
}

/// A marker hidden for three frames is coasted on its prediction (kept at
/// its segment's length from its parent), flagged at zero confidence, and
/// re-acquired when it reappears.
#[test]
fn a_hidden_marker_is_coasted_and_flagged_then_recovered() {
    let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 3));
    let rs = RenderSettings::default();
    let ts = TrackerSettings::default();
    let mut img = RgbImage::new(rs.width, rs.height);
    let mut dets = Vec::new();
    let mut truth = Vec::new();
    for k in 0..40 {
        let t = 1.0 + k as f64 / FPS;
        poolside::sim::render::render(&sw, t, 0.0, &rs, &mut img);
        let v = view_at(&sw, t, &rs);
        let knee = v.to_px(sw.pose(t).get(poolside::body::Landmark::Knee), &rs);
        if (15..18).contains(&k) {
            // Occlude the knee marker with suit colour.
            for y in (knee[1] as usize).saturating_sub(7)..(knee[1] as usize + 8) {
                for x in (knee[0] as usize).saturating_sub(7)..(knee[0] as usize + 8) {
                    img.set(x.min(rs.width - 1), y.min(rs.height - 1), [245, 120, 20]);
                }
            }
        }
        dets.push(detect(&img, &ts));
        truth.push(knee);
    }
    let tr = track(&dets, &ts);
    let ki = poolside::body::Landmark::Knee.index();
    for k in 15..18 {
        let p = tr.frames[k].points[ki];
        assert!(p.predicted && p.confidence < LOW_CONFIDENCE);
        let e = ((p.px[0] - truth[k][0]).powi(2) + (p.px[1] - truth[k][1]).powi(2)).sqrt();
        assert!(e < 25.0, "coasted {e} px");
    }
    // Re-acquired in the first frame it shows again.
    let p = tr.frames[18].points[ki];
    assert!(!p.predicted && p.confidence > 0.5);
    // Afterwards every frame is within the acceptance's 2 px; the tracker
    // may still coast the knee on a frame where its blob is not assigned
    // (two such frames in this stretch of the re-phased t1 kick), flagged.
    let mut coasted = 0;
    for k in 18..40 {
        let p = tr.frames[k].points[ki];
        let e = ((p.px[0] - truth[k][0]).powi(2) + (p.px[1] - truth[k][1]).powi(2)).sqrt();
        println!(
            "frame {k}: predicted {} conf {:.2} err {e:.2} px",
            p.predicted, p.confidence
        );
        if p.predicted {
            coasted += 1;
            assert!(p.confidence < LOW_CONFIDENCE, "frame {k}");
            assert!(e < 2.0, "frame {k}: coasted {e} px");
        } else {
            assert!(e < 0.5, "frame {k}: {e} px");
        }
    }
    assert!(coasted <= 3, "{coasted} of 22 frames coasted");
    let series = tr.to_point_series(&(0..40).map(|k| k as f64 / FPS).collect::<Vec<_>>());
    let flagged = series.flagged();
    assert!(flagged.iter().any(|&(f, l)| f == 16 && l.index() == ki));
}

/// Figures only (`--ignored`; `SEEDS=2,3` to choose): the marker error on
/// other seeds of t1 (other kick phases, noise and JPEG realisations).
#[test]
#[ignore]
fn tracking_error_on_other_seeds() {
    let seeds: Vec<u64> = std::env::var("SEEDS")
        .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or((2..7).collect());
    for seed in seeds {
        let f = film(200, seed);
        let (mut se, mut worst, mut low, mut n) = (0.0, 0.0f64, 0, 0.0);
        for (k, fr) in f.tracked.frames.iter().enumerate() {
            let t = f.t_mid[k];
            let v = view_at(&f.sw, t, &f.rs);
            let pose = f.sw.pose(t);
            for l in MARKED {
                let p = v.to_px(pose.get(l), &f.rs);
                let q = fr.points[l.index()];
                let e2 = (p[0] - q.px[0]).powi(2) + (p[1] - q.px[1]).powi(2);
                se += e2;
                n += 1.0;
                worst = worst.max(e2.sqrt());
                if q.confidence < LOW_CONFIDENCE {
                    low += 1;
                }
                if std::env::var("TRACK_DEBUG").is_ok() && e2.sqrt() > 2.0 {
                    println!(
                        "  frame {k} {l:?} err {:.2} conf {:.2} predicted {} at {:.1?} truth {:.1?}",
                        e2.sqrt(),
                        q.confidence,
                        q.predicted,
                        q.px,
                        p
                    );
                }
            }
        }
        println!(
            "seed {seed}: init frame {:?}, RMS {:.3} px, worst {worst:.2} px, low-confidence points {low}",
            f.tracked.init_frame,
            (se / n).sqrt()
        );
    }
}

/// A film as the synthetic camera makes it, optionally with dropped frames
/// (the camera's own drop injector): the frames delivered, their
/// mid-exposure times, tracked with those times.
struct Film {
    sw: VirtualSwimmer,
    rs: RenderSettings,
    t_mid: Vec<f64>,
    dropped: usize,
    tracked: poolside::video::tracking::TrackResult,
}

fn film_with(seed: u64, frames: usize, blur: bool, drops: Option<(f64, u32)>) -> Film {
    use poolside::sim::camera::FrameDropper;
    let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, seed));
    let rs = RenderSettings {
        motion_blur: blur,
        noise_sd: 2.0,
        ..Default::default()
    };
    let mut rng = Rng::new(seed ^ 0xF11);
    let (mut img, mut scratch) = (RgbImage::new(rs.width, rs.height), Default::default());
    let ts = TrackerSettings::default();
    let mut dropper = drops.map(|(r, m)| FrameDropper::new(r, m, seed));
    let (mut dets, mut t_mid, mut dropped, mut pending) = (Vec::new(), Vec::new(), 0, 0);
    for k in 0..frames {
        // The first frames are always delivered (the camera starting).
        if k >= 3 && dropper.as_mut().is_some_and(|d| d.drop_next()) {
            pending += 1;
            continue;
        }
        // Counted once a later frame shows the gap (as the tracker can).
        dropped += pending;
        pending = 0;
        let end = 1.0 + (k + 1) as f64 / FPS;
        let mid = render_exposure(&sw, end, FPS, &rs, &mut rng, &mut scratch, &mut img);
        let decoded = RgbImage::decode_jpeg(&img.encode_jpeg(85).unwrap()).unwrap();
        dets.push(detect(&decoded, &ts));
        t_mid.push(mid);
    }
    let tracked = track_with_times(&dets, &t_mid, &ts);
    Film {
        sw,
        rs,
        t_mid,
        dropped,
        tracked,
    }
}

/// Against truth: RMS over the measured (not coasted) positions, the worst
/// measured position, the worst confident one (≥ LOW_CONFIDENCE), and how
/// many were not measured.
struct Errors {
    rms: f64,
    worst: f64,
    worst_confident: f64,
    missing: usize,
    points: usize,
}

fn errors(f: &Film) -> Errors {
    errors_of(f, &f.tracked)
}

fn errors_of(f: &Film, tracked: &poolside::video::tracking::TrackResult) -> Errors {
    let (mut sq, mut n, mut worst, mut worst_c, mut missing) = (0.0, 0, 0.0f64, 0.0f64, 0);
    for (k, fr) in tracked.frames.iter().enumerate() {
        let v = view_at(&f.sw, f.t_mid[k], &f.rs);
        let pose = f.sw.pose(f.t_mid[k]);
        for l in MARKED {
            let q = fr.points[l.index()];
            if q.predicted {
                missing += 1;
                continue;
            }
            let p = v.to_px(pose.get(l), &f.rs);
            let e = ((p[0] - q.px[0]).powi(2) + (p[1] - q.px[1]).powi(2)).sqrt();
            if std::env::var("TRACK_DEBUG").is_ok() && e > 2.0 {
                println!("  frame {k} {l:?} err {e:.2} conf {:.2}", q.confidence);
            }
            sq += e * e;
            n += 1;
            worst = worst.max(e);
            if q.confidence >= LOW_CONFIDENCE {
                worst_c = worst_c.max(e);
            }
        }
    }
    Errors {
        rms: (sq / n.max(1) as f64).sqrt(),
        worst,
        worst_confident: worst_c,
        missing,
        points: tracked.frames.len() * MARKED.len(),
    }
}

fn report(label: &str, f: &Film, e: &Errors) {
    let q = &f.tracked.quality;
    println!(
        "{label}: {} frames ({} dropped, tracker counted {:?}), RMS {:.3} px, worst {:.2} px (confident {:.2}), missing {} of {}, low-confidence share {:.4}, link length RMS {:.4} worst {:.4} ({:?}), gaps {}, longest {} frames, re-acquired {}",
        q.frames,
        f.dropped,
        q.frames_dropped,
        e.rms,
        e.worst,
        e.worst_confident,
        e.missing,
        e.points,
        q.low_confidence_share(),
        q.link_length_rms_rel,
        q.link_length_worst_rel,
        q.worst_link,
        q.gaps,
        q.longest_gap_frames,
        q.reacquired_points
    );
}

/// Issue 11's defect: sharp (unblurred) markers mis-tracked because JPEG's
/// halved chroma turns the suit's sharp edge against the water into thin
/// dark slivers that read as marker; one as heavy as a marker took the
/// ankle, the toe took the ankle's blob and stayed there. Over 6 s of a
/// sharp film (seed 4 is the run of the issue) the RMS must be well under
/// 1 px (the sharp-frame unit test gets 0.11 px on 20 frames), every
/// measured point within 5 px of truth (a wrong identity is a marker
/// spacing off, 11 px or more; at the finger tip, where the marker
/// overhangs the suit's edge, JPEG's edge slivers still pull a few frames
/// by 3–4 px), the leg and trunk links within 2 % RMS of their medians
/// (a 3 px toe error is 8 % of the 38 px foot), and at most 1 % of
/// positions missing.
#[test]
fn sharp_markers_hold_over_a_six_second_run() {
    for seed in [4, 5] {
        let f = film_with(seed, 300, false, None);
        let e = errors(&f);
        report(&format!("sharp seed {seed}"), &f, &e);
        assert!(e.rms < 0.5, "seed {seed}: RMS {}", e.rms);
        assert!(e.worst < 5.0, "seed {seed}: worst {}", e.worst);
        assert!(
            e.missing * 100 <= e.points,
            "seed {seed}: {} missing",
            e.missing
        );
        let q = &f.tracked.quality;
        for l in &q.links {
            if ["foot", "shank", "thigh", "trunk"].contains(&l.name) {
                assert!(l.rms_rel < 0.02, "seed {seed}: {l:?}");
                assert!(l.worst_rel < 0.1, "seed {seed}: {l:?}");
            }
        }
        assert_eq!(q.frames_dropped, Some(0));
    }
}

/// Dropped frames, single and runs of up to 15 (15 % of 300 frames, the
/// camera's own injector): across a gap the legs are found again from the
/// hip by their segment lengths, not extrapolated. What is given must be
/// right — every measured point within 5 px of truth (a wrong identity is
/// a marker spacing, 11 px or more, off) — and what is not measured is a
/// gap: at most 5 % of the delivered positions. The tracker counts the
/// dropped frames from the times.
#[test]
fn dropped_frames_leave_gaps_not_wrong_points() {
    for (seed, blur) in [(4, false), (4, true), (7, false)] {
        let f = film_with(seed, 300, blur, Some((0.15, 15)));
        let e = errors(&f);
        report(&format!("seed {seed} blur {blur} with drops"), &f, &e);
        assert!(f.dropped >= 20, "{} dropped", f.dropped);
        assert_eq!(f.tracked.quality.frames_dropped, Some(f.dropped));
        assert!(e.worst < 5.0, "seed {seed} blur {blur}: worst {}", e.worst);
        assert!(
            e.missing * 20 <= e.points,
            "seed {seed} blur {blur}: {} missing",
            e.missing
        );
        assert!(e.rms < 1.0, "seed {seed} blur {blur}: RMS {}", e.rms);
    }
}

/// Issue 11's acceptance table in small (the full table, seeds 1–20 ×
/// {sharp, blur} × {no drops, 15 % drops in runs of up to 15 frames}, is
/// `poolside bench validity`; its figures are in docs/validation.md): runs
/// recorded through the real record path (simulated devices, the
/// synthetic camera in real time, so a busy machine drops frames of its
/// own on top of the injected ones) and solved by `poolside solve`. Seed 4
/// is the table's hardest: its injected drops take a quarter of the frames.
/// No run may be `valid` outside the tolerances (kick frequency within 1 %,
/// St within 3 % of the swimmer's truth); a run that is not valid must say
/// why; and where the camera's longest gap is at most 15 frames (the
/// injected ones; gaps up to a kick are bridged from the neighbouring
/// kicks) and at most about a quarter of the frames is lost, the run must
/// be valid. A starved camera (a loaded machine) can drop far more; such a
/// run must still not be valid outside tolerance.
#[test]
fn recorded_runs_are_valid_within_tolerance_or_say_why() {
    use poolside::bench_validity::{Case, row, run_case, summary};
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_poolside"));
    let root = std::env::temp_dir().join(format!("poolside-validity-test-{}", std::process::id()));
    let session = root.join("2026-12-18_validity");
    let mut rs = Vec::new();
    for seed in [4] {
        for drops in [None, Some((0.15, 15))] {
            for blur in [false, true] {
                let case = Case {
                    seed,
                    blur,
                    drops,
                    duration_s: 6.0,
                };
                let r = run_case(exe, &session, &case).unwrap();
                println!("{}", row(&r));
                rs.push(r);
            }
        }
    }
    for l in summary(&rs) {
        println!("{l}");
    }
    let _ = std::fs::remove_dir_all(&root);
    // Data the chain must turn into a valid result: no camera gap longer
    // than the injected 15 frames, and no more lost than the injected
    // drops take at worst (a quarter of seed 4's frames). Beyond that a
    // loaded machine's camera has lost single frames by the hundred; their
    // interpolation makes the run questionable (`points_uncertain_share`).
    let whole = |r: &poolside::bench_validity::CaseResult| {
        r.longest_camera_gap.is_some_and(|g| g <= 15)
            && match (r.frames_dropped, r.frames_recorded) {
                (Some(d), Some(n)) => (d as f64) <= 0.26 * (n + d) as f64,
                _ => false,
            }
    };
    for r in &rs {
        assert!(
            !r.thrust_valid() || r.within_tolerance(),
            "valid but outside tolerance: {}",
            row(r)
        );
        if whole(r) {
            assert!(r.valid(), "not valid: {}", row(r));
        } else {
            assert!(r.valid() || !r.reason.is_empty(), "no reason: {}", row(r));
        }
    }
    assert!(rs.iter().any(|r| r.frames_dropped.unwrap_or(0) >= 20));
    assert!(
        rs.iter().filter(|r| whole(r)).count() >= 2,
        "the camera was starved on nearly every run: nothing to judge"
    );
}
