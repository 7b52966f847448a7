//! Tracking over time: the body order read off the first still frame, then
//! frame by frame prediction, assignment and coasting.

use super::assignment::*;
use super::*;

/// A "still" frame: after dropping specks and edge slivers, exactly nine blobs of about the
/// same mass (no marker smeared into ghosts by motion blur).
pub(super) fn still_blobs(blobs: &[Blob]) -> Option<Vec<Blob>> {
    let round = |b: &&Blob| b.minor_sd_px >= DISC_WIDTH * disc_sd(b.mass);
    let max = blobs
        .iter()
        .filter(round)
        .map(|b| b.mass)
        .fold(0.0, f64::max);
    let keep: Vec<Blob> = blobs
        .iter()
        .filter(round)
        .filter(|b| b.mass >= 0.25 * max)
        .cloned()
        .collect();
    if keep.len() != 9 {
        return None;
    }
    let mut m: Vec<f64> = keep.iter().map(|b| b.mass).collect();
    m.sort_by(f64::total_cmp);
    let med = m[4];
    (m[0] > 0.6 * med && m[8] < 1.5 * med).then_some(keep)
}

/// Orders nine blobs along the body. The hip cluster is the tightest
/// triple; of it the hip is lowest in the image (the pelvis markers are on
/// the back, up for a prone swimmer). The other six make the chain toe,
/// ankle, knee | shoulder, wrist, finger tip whose segment lengths best fit
/// the expected proportions (`segment_ratios`, one common scale). Returns
/// blob indices in `MARKED` order and whether the head is towards +u.
pub(super) fn body_order(
    blobs: &[Blob],
    ratios: &[f64; 6],
    head_right: Option<bool>,
) -> Option<(Vec<usize>, bool)> {
    if blobs.len() != 9 {
        return None;
    }
    let c = |i: usize| blobs[i].centre;
    let mut best: Option<([usize; 3], f64)> = None;
    for i in 0..9 {
        for j in i + 1..9 {
            for k in j + 1..9 {
                let m = d2(c(i), c(j)).max(d2(c(i), c(k))).max(d2(c(j), c(k)));
                if best.is_none_or(|b| m < b.1) {
                    best = Some(([i, j, k], m));
                }
            }
        }
    }
    let (cluster, spread2) = best?;
    let extent = (0..9)
        .flat_map(|i| (0..9).map(move |j| (i, j)))
        .map(|(i, j)| d2(c(i), c(j)))
        .fold(0.0, f64::max)
        .sqrt();
    if spread2.sqrt() > 0.15 * extent {
        return None;
    }
    let hip = *cluster
        .iter()
        .max_by(|&&a, &&b| c(a)[1].total_cmp(&c(b)[1]))?;
    let rest: Vec<usize> = (0..9).filter(|i| !cluster.contains(i)).collect();
    let perms3 = |v: [usize; 3]| {
        [
            [v[0], v[1], v[2]],
            [v[0], v[2], v[1]],
            [v[1], v[0], v[2]],
            [v[1], v[2], v[0]],
            [v[2], v[0], v[1]],
            [v[2], v[1], v[0]],
        ]
    };
    let mut best_chain: Option<([usize; 7], f64)> = None;
    for mask in 0u32..64 {
        if mask.count_ones() != 3 {
            continue;
        }
        let leg: Vec<usize> = (0..6)
            .filter(|b| mask & (1 << b) != 0)
            .map(|b| rest[b])
            .collect();
        let arm: Vec<usize> = (0..6)
            .filter(|b| mask & (1 << b) == 0)
            .map(|b| rest[b])
            .collect();
        for l in perms3([leg[0], leg[1], leg[2]]) {
            for a in perms3([arm[0], arm[1], arm[2]]) {
                let chain = [l[0], l[1], l[2], hip, a[0], a[1], a[2]];
                let d: Vec<f64> = chain
                    .windows(2)
                    .map(|w| d2(c(w[0]), c(w[1])).sqrt())
                    .collect();
                let sc = d.iter().zip(ratios).map(|(d, r)| d * r).sum::<f64>()
                    / ratios.iter().map(|r| r * r).sum::<f64>();
                if sc <= 0.0 {
                    continue;
                }
                let score: f64 = d
                    .iter()
                    .zip(ratios)
                    .map(|(d, r)| (d / (sc * r) - 1.0).powi(2))
                    .sum();
                if best_chain.is_none_or(|b| score < b.1) {
                    best_chain = Some((chain, score));
                }
            }
        }
    }
    let (ch, score) = best_chain?;
    if score > 1.0 {
        return None;
    }
    let right = c(ch[6])[0] > c(ch[0])[0];
    if head_right.is_some_and(|h| h != right) {
        return None;
    }
    // Pelvis markers: the lower one is nearer the toes along the trunk.
    let trunk = [c(ch[4])[0] - c(hip)[0], c(ch[4])[1] - c(hip)[1]];
    let along = |i: usize| (c(i)[0] - c(hip)[0]) * trunk[0] + (c(i)[1] - c(hip)[1]) * trunk[1];
    let mut pel: Vec<usize> = cluster.iter().copied().filter(|&i| i != hip).collect();
    pel.sort_by(|&a, &b| along(a).total_cmp(&along(b)));
    Some((
        vec![
            ch[0], ch[1], ch[2], hip, pel[0], pel[1], ch[4], ch[5], ch[6],
        ],
        right,
    ))
}

/// After a marker has been lost this many frames its motion is no longer
/// extrapolated; it is found again only from its chain by the rigid links.
pub(super) const MAX_COAST_FRAMES: usize = 3;

pub(super) fn track_inner(
    detections: &[Detection],
    t_s: Option<&[f64]>,
    s: &TrackerSettings,
) -> TrackResult {
    let nf = detections.len();
    let empty = TrackedPoint {
        px: [f64::NAN, f64::NAN],
        confidence: 0.0,
        predicted: true,
    };
    let mut frames: Vec<FrameTrack> = detections
        .iter()
        .map(|d| FrameTrack {
            points: [empty; N_POINTS],
            bbox: d.bbox,
            silhouette_px: d.silhouette_px,
            silhouette_centre: d.silhouette_centre,
            blobs: d.blobs.len(),
        })
        .collect();
    let mut notes = Vec::new();
    // Frames the camera dropped before each frame, from the times.
    let dropped_before: Vec<usize> = match t_s {
        Some(t) if t.len() == nf && nf >= 3 => {
            let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            steps.sort_by(f64::total_cmp);
            let dt = steps[steps.len() / 2];
            (0..nf)
                .map(|f| {
                    if f == 0 || dt.is_nan() || dt <= 0.0 {
                        return 0;
                    }
                    let step = t[f] - t[f - 1];
                    if step > 1.5 * dt {
                        ((step / dt).round() as usize).saturating_sub(1)
                    } else {
                        0
                    }
                })
                .collect()
        }
        _ => vec![0; nf],
    };
    let frames_dropped = t_s.map(|_| dropped_before.iter().sum::<usize>());
    // Body order from the first still frame.
    let init = (0..nf).find_map(|f| {
        let still = still_blobs(&detections[f].blobs)?;
        let (order, right) = body_order(&still, &s.segment_ratios, s.head_right)?;
        Some((
            f,
            order
                .iter()
                .map(|&i| still[i].clone())
                .collect::<Vec<Blob>>(),
            right,
        ))
    });
    let Some((f0, start, right)) = init else {
        notes.push(
            "no frame shows the nine markers sharp and in body order: nothing tracked".into(),
        );
        let quality = TrackingQuality::of(&frames, &dropped_before, frames_dropped, 0);
        return TrackResult {
            frames,
            init_frame: None,
            head_right: s.head_right.unwrap_or(true),
            marker_mass_px: 0.0,
            notes,
            quality,
        };
    };
    let mut masses: Vec<f64> = start.iter().map(|b| b.mass).collect();
    masses.sort_by(f64::total_cmp);
    let expected = masses[masses.len() / 2].max(3.0);

    let links: Vec<f64> = LINKS
        .iter()
        .map(|&(a, b)| d2(start[a].centre, start[b].centre).sqrt())
        .collect();
    let pelvis_template: Vec<[f64; 2]> = PELVIS.iter().map(|&j| start[j].centre).collect();
    let head = if right { [1.0, 0.0] } else { [-1.0, 0.0] };

    let mut reacquired = 0usize;
    let mut restarts = 0usize;
    let mut run = |range: Box<dyn Iterator<Item = usize>>, frames: &mut Vec<FrameTrack>| {
        let mut tracks: Vec<Track> = vec![Track::default(); MARKED.len()];
        for (k, b) in start.iter().enumerate() {
            tracks[k].push(b.centre, true);
        }
        let mut prev: Option<usize> = None;
        for f in range {
            // Frames skipped since the previous one in this direction.
            let gap = prev.map_or(0, |p: usize| {
                let (a, b) = (p.min(f), p.max(f));
                dropped_before[a + 1..=b].iter().sum::<usize>()
            });
            prev = Some(f);
            if gap > 0 {
                for t in &mut tracks {
                    t.skip(gap);
                }
            }
            // The whole hip cluster lost: everything hangs from it, so start
            // again from body order on the next still frame.
            if PELVIS.iter().all(|&j| tracks[j].misses > 2)
                && let Some(still) = still_blobs(&detections[f].blobs)
                && let Some((order, _)) = body_order(&still, &s.segment_ratios, Some(right))
            {
                for (k, &i) in order.iter().enumerate() {
                    tracks[k] = Track::default();
                    tracks[k].push(still[i].centre, true);
                }
                restarts += 1;
            }
            let mut pred: Vec<[f64; 2]> = tracks
                .iter()
                .enumerate()
                .map(|(k, t)| {
                    // The legs are not extrapolated across a gap, nor any
                    // chain marker lost for long: they come back by links.
                    let chain = !PELVIS.contains(&k);
                    let leg = k <= 2;
                    if (leg && gap > 0) || (chain && t.misses > MAX_COAST_FRAMES) {
                        [f64::NAN, f64::NAN]
                    } else {
                        t.predict().unwrap_or([f64::NAN, f64::NAN])
                    }
                })
                .collect();
            let gate: Vec<f64> = tracks
                .iter()
                .map(|t| s.gate_px * (1.0 + 0.3 * t.misses.min(10) as f64))
                .collect();
            let sigma: Vec<f64> = tracks.iter().map(|t| t.sigma(s.gate_px)).collect();
            let cands = candidates(&detections[f].blobs, &pred, expected);
            let misses: Vec<usize> = tracks.iter().map(|t| t.misses).collect();
            let mut meas = assign_frame(&cands, &pred, &gate, &sigma, &misses, &links);
            // Frames dropped unseen (no times) show as a leg far from its
            // prediction or lost: then the legs are found by structure.
            let far = (0..3)
                .filter(|&k| {
                    meas[k].is_some_and(|m| {
                        pred[k][0].is_finite() && d2(m.0, pred[k]).sqrt() > 3.0 * sigma[k]
                    })
                })
                .count();
            let lost = (0..3).filter(|&k| meas[k].is_none()).count();
            if gap == 0 && (far >= 1 || lost >= 2) {
                for p in pred.iter_mut().take(3) {
                    *p = [f64::NAN, f64::NAN];
                }
                meas = assign_frame(&cands, &pred, &gate, &sigma, &misses, &links);
            }
            let mut pts: Vec<TrackedPoint> = (0..MARKED.len())
                .map(|k| match meas[k] {
                    Some((c, mass, shared)) => {
                        let r = mass / expected;
                        let cm = r.min(1.0 / r).clamp(0.0, 1.0).sqrt();
                        let dd = d2(pred[k], c).sqrt();
                        // A wrong blob is a marker spacing off, more than
                        // 5 px; the prediction's own spread adds to that.
                        let cd = (-0.5 * (dd / (sigma[k] + 5.0)).powi(2)).exp();
                        let conf = cm * cd * if shared { 0.85 } else { 1.0 };
                        TrackedPoint {
                            px: c,
                            confidence: conf.clamp(0.0, 1.0),
                            predicted: false,
                        }
                    }
                    None => TrackedPoint {
                        px: pred[k],
                        confidence: 0.0,
                        predicted: true,
                    },
                })
                .collect();
            // A lost pelvis marker from the other two: the cluster is rigid.
            let seen: Vec<usize> = (0..3).filter(|&i| meas[PELVIS[i]].is_some()).collect();
            if seen.len() == 2 {
                let q: Vec<[f64; 2]> = seen.iter().map(|&i| pelvis_template[i]).collect();
                let p: Vec<[f64; 2]> = seen.iter().map(|&i| pts[PELVIS[i]].px).collect();
                let (cq, cp, [c, sn]) = rigid_fit(&q, &p);
                let i = (0..3).find(|i| !seen.contains(i)).unwrap_or(0);
                let t = pelvis_template[i];
                let (x, y) = (t[0] - cq[0], t[1] - cq[1]);
                let conf = 0.8
                    * pts[PELVIS[seen[0]]]
                        .confidence
                        .min(pts[PELVIS[seen[1]]].confidence);
                pts[PELVIS[i]] = TrackedPoint {
                    px: [cp[0] + c * x - sn * y, cp[1] + sn * x + c * y],
                    confidence: conf,
                    predicted: false,
                };
            }
            // Chain markers still missing: from the hip outwards by the
            // rigid links, on blobs the rest of the body did not take.
            let mut cand_of: Vec<Option<usize>> = meas
                .iter()
                .map(|m| m.and_then(|m| cands.iter().position(|c| c.centre == m.0)))
                .collect();
            let mut used = vec![false; cands.len()];
            for c in cand_of.iter().flatten() {
                used[*c] = true;
            }
            let mut placed_now = [false; MARKED.len()];
            for chain in [&LEG_CHAIN[..], &ARM_CHAIN[..]] {
                let known: Vec<Option<[f64; 2]>> = pts
                    .iter()
                    .map(|p| (!p.predicted && p.px[0].is_finite()).then_some(p.px))
                    .collect();
                let leg = chain[0].0 == 2;
                let (h, sh) = (pts[3], pts[6]);
                let axis = if leg && h.px[0].is_finite() && sh.px[0].is_finite() {
                    let (dx, dy) = (sh.px[0] - h.px[0], sh.px[1] - h.px[1]);
                    let n = dx.hypot(dy).max(1e-9);
                    [-dx / n, -dy / n]
                } else if leg {
                    [-head[0], -head[1]]
                } else {
                    head
                };
                let tail = place_chain(
                    chain, &cands, &used, &cand_of, &known, axis, &links, &pred, &sigma,
                );
                for &(m, _) in &tail {
                    if let Some(old) = cand_of[m] {
                        used[old] = false;
                    }
                }
                for (m, c) in tail {
                    cand_of[m] = c;
                    match c {
                        Some(c) => {
                            used[c] = true;
                            let was = meas[m].map(|x| x.0);
                            let r = cands[c].mass / expected;
                            // Found by structure, not by motion: a little
                            // less sure.
                            let conf = 0.8 * r.min(1.0 / r).clamp(0.0, 1.0).sqrt();
                            meas[m] = Some((cands[c].centre, cands[c].mass, cands[c].shared));
                            if was != Some(cands[c].centre) {
                                pts[m] = TrackedPoint {
                                    px: cands[c].centre,
                                    confidence: conf,
                                    predicted: false,
                                };
                                placed_now[m] = true;
                                reacquired += 1;
                            }
                        }
                        None => {
                            meas[m] = None;
                            pts[m] = TrackedPoint {
                                px: pred[m],
                                confidence: 0.0,
                                predicted: true,
                            };
                        }
                    }
                }
            }
            // A coasted leg marker keeps its segment's length from its parent.
            for &(child, parent) in &LEG {
                let (pc, pp) = (pts[child], pts[parent]);
                if pc.predicted && pc.px[0].is_finite() && pp.px[0].is_finite() {
                    let li = LINKS
                        .iter()
                        .position(|&l| l == (child, parent))
                        .expect("leg links are links");
                    let d = d2(pc.px, pp.px).sqrt();
                    if d > 1e-6 {
                        let k = links[li] / d;
                        pts[child].px = [
                            pp.px[0] + k * (pc.px[0] - pp.px[0]),
                            pp.px[1] + k * (pc.px[1] - pp.px[1]),
                        ];
                    }
                }
            }
            for (k, l) in MARKED.iter().enumerate() {
                frames[f].points[l.index()] = pts[k];
                if pts[k].px[0].is_finite() {
                    if let Some((c, _, _)) = meas[k]
                        && pred[k][0].is_finite()
                        && !placed_now[k]
                    {
                        tracks[k].learn(d2(c, pred[k]).sqrt(), s.gate_px);
                    }
                    tracks[k].push(pts[k].px, !pts[k].predicted);
                } else {
                    tracks[k].misses += 1;
                }
            }
        }
    };
    run(Box::new(f0..nf), &mut frames);
    run(Box::new((0..f0).rev()), &mut frames);
    // The elbow on the shoulder–wrist line.
    let (sh, el, wr) = (
        Landmark::Shoulder.index(),
        Landmark::Elbow.index(),
        Landmark::Wrist.index(),
    );
    for f in &mut frames {
        let (a, b) = (f.points[sh], f.points[wr]);
        let r = s.elbow_ratio;
        f.points[el] = TrackedPoint {
            px: [
                a.px[0] + r * (b.px[0] - a.px[0]),
                a.px[1] + r * (b.px[1] - a.px[1]),
            ],
            confidence: a.confidence.min(b.confidence),
            predicted: a.predicted || b.predicted,
        };
    }
    let lost = frames
        .iter()
        .flat_map(|f| MARKED.iter().map(move |l| f.points[l.index()].predicted))
        .filter(|&p| p)
        .count();
    if lost > 0 {
        notes.push(format!(
            "{lost} marker positions were not seen: they are gaps (their prediction is kept for review at zero confidence)"
        ));
    }
    if reacquired > 0 {
        notes.push(format!(
            "{reacquired} marker positions were found again from the body's segment lengths"
        ));
    }
    if restarts > 0 {
        notes.push(format!(
            "the hip markers were lost and the body order read again {restarts} times"
        ));
    }
    let quality = TrackingQuality::of(&frames, &dropped_before, frames_dropped, reacquired);
    TrackResult {
        frames,
        init_frame: Some(f0),
        head_right: right,
        marker_mass_px: expected,
        notes,
        quality,
    }
}
