use super::*;
use crate::bench::render_exposure;
use crate::sim::render::{RenderSettings, render, view_at};
use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};

/// Sharp frames: every marker within 0.5 px and confident.
#[test]
fn markers_are_found_where_the_truth_says() {
    let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
    let rs = RenderSettings::default();
    let mut img = RgbImage::new(rs.width, rs.height);
    let mut dets = Vec::new();
    let mut truth = Vec::new();
    for k in 0..20 {
        let t = 1.0 + k as f64 * 0.02;
        render(&sw, t, 0.0, &rs, &mut img);
        dets.push(detect(&img, &TrackerSettings::default()));
        let v = view_at(&sw, t, &rs);
        truth.push(sw.pose(t).points.map(|p| v.to_px(p, &rs)));
    }
    let tr = track(&dets, &TrackerSettings::default());
    assert!(tr.head_right);
    let (mut worst, mut worst_at, mut sq, mut n) = (0.0_f64, None, 0.0, 0);
    for (k, (f, t)) in tr.frames.iter().zip(&truth).enumerate() {
        for l in MARKED {
            let e = d2(f.points[l.index()].px, t[l.index()]).sqrt();
            if e > worst {
                (worst, worst_at) = (e, Some((k, l)));
            }
            sq += e * e;
            n += 1;
            assert!(
                k < 3 || f.points[l.index()].confidence > 0.5,
                "{l:?} {:?} truth {:?}",
                f.points[l.index()],
                t[l.index()]
            );
        }
    }
    // Sharp markers: sub-pixel centroids. A marker whose disc touches
    // the suit's edge or a neighbour loses a little symmetry, hence the
    // worst case is allowed 1 px while the RMS must stay well under.
    let rms = (sq / n as f64).sqrt();
    println!("sharp markers: RMS {rms:.3} px, worst {worst:.3} px at {worst_at:?}");
    assert!(rms < 0.3, "{rms}");
    assert!(worst < 1.0, "{worst} at {worst_at:?}");
}

#[test]
fn blank_frames_give_nothing_not_a_panic() {
    let dets = vec![detect(&RgbImage::new(64, 48), &TrackerSettings::default()); 3];
    let tr = track(&dets, &TrackerSettings::default());
    assert!(tr.init_frame.is_none());
    assert!(tr.frames[0].points[0].px[0].is_nan());
    let _ = detect(&RgbImage::new(2, 2), &TrackerSettings::default());
}

mod debug {
    use super::*;
    use crate::sim::render::{RenderSettings, view_at};
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    #[test]
    #[ignore]
    fn dump_blobs() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let rs = RenderSettings {
            motion_blur: true,
            noise_sd: 2.0,
            ..Default::default()
        };
        let mut img = RgbImage::new(rs.width, rs.height);
        let mut rng = crate::rng::Rng::new(3);
        let mut sc = Default::default();
        let mut dets = Vec::new();
        let mut truths = Vec::new();
        for k in 0..12 {
            let end = 0.7 + (k + 1) as f64 / 50.0;
            let t = render_exposure(&sw, end, 50.0, &rs, &mut rng, &mut sc, &mut img);
            let img = RgbImage::decode_jpeg(&img.encode_jpeg(85).unwrap()).unwrap();
            let d = detect(&img, &TrackerSettings::default());
            let v = view_at(&sw, t, &rs);
            println!("frame {k} bbox {:?} blobs {}", d.bbox, d.blobs.len());
            let tr: Vec<[f64; 2]> = MARKED
                .iter()
                .map(|l| v.to_px(sw.pose(t).get(*l), &rs))
                .collect();
            for (l, p) in MARKED.iter().zip(&tr) {
                println!("  truth {:?} {:.1?}", l, p);
            }
            for b in &d.blobs {
                println!(
                    "  blob {:.1?} mass {:.1} n {}",
                    b.centre,
                    b.mass,
                    b.pixels.len()
                );
            }
            dets.push(d);
            truths.push(tr);
        }
        let r = track(&dets, &TrackerSettings::default());
        println!("init {:?} right {}", r.init_frame, r.head_right);
        for (k, f) in r.frames.iter().enumerate() {
            for (j, l) in MARKED.iter().enumerate() {
                let p = f.points[l.index()];
                println!(
                    "  f{k} {:?} {:.1?} c {:.2} pred {} err {:.2}",
                    l,
                    p.px,
                    p.confidence,
                    p.predicted,
                    d2(p.px, truths[k][j]).sqrt()
                );
            }
        }
    }
}
mod motion_dump {
    use super::*;
    use crate::sim::render::{RenderSettings, view_at};
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    /// Figures only: image speeds and spacing of the markers on t1
    /// (`cargo test --lib dump_marker_motion -- --ignored --nocapture`).
    #[test]
    #[ignore]
    fn dump_marker_motion() {
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, 1));
        let rs = RenderSettings::default();
        let at = |t: f64| {
            let v = view_at(&sw, t, &rs);
            sw.pose(t).points.map(|p| v.to_px(p, &rs))
        };
        let mut vmax = [0.0f64; 10];
        let mut dmin = [[f64::INFINITY; 10]; 10];
        for k in 0..400 {
            let t = 1.0 + k as f64 * 0.005;
            let (a, b) = (at(t), at(t + 0.02));
            for l in 0..10 {
                vmax[l] = vmax[l].max(d2(a[l], b[l]).sqrt());
                for m in 0..10 {
                    dmin[l][m] = dmin[l][m].min(d2(a[l], a[m]).sqrt());
                }
            }
        }
        for l in MARKED {
            let i = l.index();
            let near = MARKED
                .iter()
                .filter(|m| **m != l)
                .map(|m| (dmin[i][m.index()], m.name()))
                .fold((f64::INFINITY, ""), |a, b| if b.0 < a.0 { b } else { a });
            println!(
                "{:<13} max {:.1} px/frame, nearest {} at {:.1} px",
                l.name(),
                vmax[i],
                near.1,
                near.0
            );
        }
    }
}
mod fraction_dump {
    use super::*;
    use crate::sim::render::{RenderSettings, view_at};
    use crate::sim::swimmer::{SwimmerParams, Technique, VirtualSwimmer};
    /// Diagnostic only: blobs and the marker/suit fractions (percent) around
    /// one landmark of the blurred t1 film (`DUMP_SEED`, `DUMP_FROM`,
    /// `DUMP_TO`, `DUMP_LANDMARK` as an index into `Landmark::ALL`).
    #[test]
    #[ignore]
    fn dump_fractions() {
        let env = |k: &str, d: usize| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let seed = env("DUMP_SEED", 1) as u64;
        let sw = VirtualSwimmer::new(SwimmerParams::preset(Technique::T1, seed));
        let rs = RenderSettings {
            motion_blur: true,
            noise_sd: 2.0,
            ..Default::default()
        };
        let mut rng = crate::rng::Rng::new(seed ^ 0xF11);
        let mut img = RgbImage::new(rs.width, rs.height);
        let mut sc = Default::default();
        let env = |k: &str, d: usize| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let (from, to, li) = (
            env("DUMP_FROM", 11),
            env("DUMP_TO", 16),
            env("DUMP_LANDMARK", 0),
        );
        for k in 0..to {
            let end = 0.7 + (k + 1) as f64 / 50.0;
            let t = render_exposure(&sw, end, 50.0, &rs, &mut rng, &mut sc, &mut img);
            if k < from {
                continue;
            }
            let dec = RgbImage::decode_jpeg(&img.encode_jpeg(85).unwrap()).unwrap();
            let v = view_at(&sw, t, &rs);
            let lm = Landmark::ALL[li];
            let toe = v.to_px(sw.pose(t).get(lm), &rs);
            let t0 = v.to_px(sw.pose(t - 0.01).get(lm), &rs);
            let t1 = v.to_px(sw.pose(t + 0.01).get(lm), &rs);
            println!("frame {k} toe {toe:.1?} from {t0:.1?} to {t1:.1?}");
            for (seed, grow) in [(0.28, 0.27)] {
                let ts = TrackerSettings {
                    seed_fraction: seed,
                    grow_fraction: grow,
                    ..Default::default()
                };
                let d = detect(&dec, &ts);
                for b in &d.blobs {
                    if d2(b.centre, toe).sqrt() < 45.0 {
                        println!(
                            "  {seed}/{grow}: blob {:.2?} mass {:.1} n {} err {:.2}",
                            b.centre,
                            b.mass,
                            b.pixels.len(),
                            d2(b.centre, toe).sqrt()
                        );
                    }
                }
            }
            let (d, fr) = detect_with_fractions(&dec, &TrackerSettings::default());
            let fr = fr.unwrap();
            println!(
                "  bbox {:?} roi x0 {} y0 {} w {} h {}",
                d.bbox, fr.x0, fr.y0, fr.w, fr.h
            );
            let mut grid = String::new();
            for dy in -14i32..=14 {
                for dx in -8i32..=8 {
                    let (x, y) = ((toe[0] as i32 + dx) as usize, (toe[1] as i32 + dy) as usize);
                    let (m, su) = fr.at(x, y).unwrap_or((f32::NAN, f32::NAN));
                    grid.push_str(&format!("{:4.0}/{:<3.0}", 100.0 * m, 100.0 * su));
                }
                grid.push('\n');
            }
            println!("{grid}");
        }
    }
}
