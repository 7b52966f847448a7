//! Assigning one frame's blobs to the markers: candidates (fragments joined,
//! merged markers split), the optimal assignment with rigid-link costs, the
//! pelvis as a rigid body, and chains re-placed by their links' lengths.

use super::detection::blob_shape;
use super::{Blob, d2};

/// Minor-axis standard deviation of a disc of this area (pixels): r/2.
pub(super) fn disc_sd(mass_px: f64) -> f64 {
    0.5 * (mass_px.max(0.0) / std::f64::consts::PI).sqrt()
}

/// A marker, sharp or smeared, is at least this fraction of a disc's width
/// across ([`disc_sd`]); JPEG slivers along the suit's edge (2–3 px thick)
/// are well under, and a disc's JPEG-softened edge only widens it.
pub(super) const DISC_WIDTH: f64 = 0.7;

/// Per-landmark track state.
#[derive(Clone, Default)]
pub(super) struct Track {
    /// Recent positions (newest last), measured or coasted.
    pub(super) hist: Vec<[f64; 2]>,
    pub(super) misses: usize,
    /// Running mean square of the prediction's error, px².
    pub(super) innov2: Option<f64>,
}

impl Track {
    /// Constant acceleration from three measured positions (a marker on a
    /// kicking leg curves: about 2 px of error a frame for the t1 toe, where
    /// constant velocity would be off by 7); a slowing velocity while
    /// coasting, since an acceleration taken from predictions compounds.
    pub(super) fn predict(&self) -> Option<[f64; 2]> {
        let h = &self.hist;
        let n = h.len();
        match n {
            0 => None,
            1 => Some(h[0]),
            _ if n == 2 => Some([
                2.0 * h[n - 1][0] - h[n - 2][0],
                2.0 * h[n - 1][1] - h[n - 2][1],
            ]),
            // Coasting: each step keeps 0.7 of the last, so a lost marker
            // drifts at most 2.3 frames' motion instead of running away.
            _ if self.misses > 0 => Some([
                h[n - 1][0] + 0.7 * (h[n - 1][0] - h[n - 2][0]),
                h[n - 1][1] + 0.7 * (h[n - 1][1] - h[n - 2][1]),
            ]),
            _ => {
                let (a, b, c) = (h[n - 1], h[n - 2], h[n - 3]);
                Some([
                    3.0 * a[0] - 3.0 * b[0] + c[0],
                    3.0 * a[1] - 3.0 * b[1] + c[1],
                ])
            }
        }
    }
    /// How far off the prediction may be (px): twice its recent RMS error,
    /// from the gate's 0.4 before there is a history, widening while coasting.
    pub(super) fn sigma(&self, gate_px: f64) -> f64 {
        let rms = self.innov2.map_or(0.4 * gate_px, f64::sqrt);
        let early = match self.hist.len() {
            0 | 1 => 3.0,
            2 => 1.5,
            _ => 1.0,
        };
        (2.0 * rms).clamp(3.0, 0.4 * gate_px) * early * (1.0 + self.misses as f64)
    }
    /// Frames the camera dropped: the history's motion no longer links up
    /// with the next frame, only its last position does.
    pub(super) fn skip(&mut self, frames: usize) {
        if let Some(&last) = self.hist.last() {
            self.hist.clear();
            self.hist.push(last);
        }
        self.misses += frames;
    }
    pub(super) fn learn(&mut self, err_px: f64, gate_px: f64) {
        let prev = self.innov2.unwrap_or((0.4 * gate_px).powi(2));
        self.innov2 = Some(0.8 * prev + 0.2 * err_px * err_px);
    }
    pub(super) fn push(&mut self, p: [f64; 2], measured: bool) {
        // Coasted positions are guesses: a re-acquired marker's motion
        // starts again from what is measured.
        if measured && self.misses > 0 {
            self.hist.clear();
        }
        self.hist.push(p);
        if self.hist.len() > 3 {
            self.hist.remove(0);
        }
        self.misses = if measured { 0 } else { self.misses + 1 };
    }
}

/// A blob, or one marker's share of a blob that holds several.
#[derive(Debug, Clone, Copy)]
pub(super) struct Candidate {
    pub(super) centre: [f64; 2],
    pub(super) mass: f64,
    pub(super) shared: bool,
}

/// Candidates for one frame: blobs heavy enough to be a marker (specks of
/// noise and compression are not); a blob heavy enough for several markers
/// whose predictions lie on it is split between them pixel by pixel
/// (k-means seeded at the predictions), which is how the hip cluster's
/// markers come apart when motion blur merges them.
pub(super) fn candidates(blobs: &[Blob], pred: &[[f64; 2]], expected: f64) -> Vec<Candidate> {
    let reach = (expected / std::f64::consts::PI).sqrt() + 3.0;
    let mut out = Vec::new();
    let min_sd = DISC_WIDTH * disc_sd(expected);
    for b in &join_fragments(blobs, expected) {
        if b.mass < 0.35 * expected || b.minor_sd_px < min_sd {
            continue;
        }
        let k = (b.mass / expected).round() as usize;
        let mut near: Vec<(usize, f64)> = Vec::new();
        if k >= 2 {
            for (j, p) in pred.iter().enumerate() {
                if !p[0].is_finite() {
                    continue;
                }
                let d = b
                    .pixels
                    .iter()
                    .map(|&(x, y, _)| d2(*p, [x as f64 + 0.5, y as f64 + 0.5]))
                    .fold(f64::INFINITY, f64::min)
                    .sqrt();
                if d <= reach {
                    near.push((j, d));
                }
            }
            near.sort_by(|a, b| a.1.total_cmp(&b.1));
            near.truncate(k);
        }
        let mut centres: Vec<[f64; 2]> = near.iter().map(|&(j, _)| pred[j]).collect();
        // Clearly several markers but too few predictions on it (after a
        // gap, predictions drift off the merged hip cluster and it would
        // never come apart again): seed the rest at the pixels farthest
        // from the seeds so far.
        let clearly = if k >= 2 {
            ((b.mass / expected) + 0.3).floor().clamp(1.0, 3.0) as usize
        } else {
            1
        };
        while centres.len() < clearly {
            let far = b
                .pixels
                .iter()
                .filter(|p| p.2 >= 0.5)
                .map(|&(x, y, _)| [x as f64 + 0.5, y as f64 + 0.5])
                .max_by(|p, q| {
                    let dist = |a: &[f64; 2]| {
                        if centres.is_empty() {
                            d2(*a, b.centre)
                        } else {
                            centres
                                .iter()
                                .map(|c| d2(*a, *c))
                                .fold(f64::INFINITY, f64::min)
                        }
                    };
                    dist(p).total_cmp(&dist(q))
                });
            match far {
                Some(f) => centres.push(f),
                None => break,
            }
        }
        if centres.len() < 2 {
            out.push(Candidate {
                centre: b.centre,
                mass: b.mass,
                shared: false,
            });
            continue;
        }
        let mut acc = vec![[0.0f64; 3]; centres.len()];
        for _ in 0..6 {
            acc.iter_mut().for_each(|a| *a = [0.0; 3]);
            for &(x, y, w) in &b.pixels {
                let p = [x as f64 + 0.5, y as f64 + 0.5];
                let j = (0..centres.len())
                    .min_by(|&i, &k| d2(p, centres[i]).total_cmp(&d2(p, centres[k])))
                    .unwrap_or(0);
                let w = w as f64;
                acc[j][0] += w * p[0];
                acc[j][1] += w * p[1];
                acc[j][2] += w;
            }
            for (c, a) in centres.iter_mut().zip(&acc) {
                if a[2] > 0.0 {
                    *c = [a[0] / a[2], a[1] / a[2]];
                }
            }
        }
        for (c, a) in centres.iter().zip(&acc) {
            if a[2] >= 0.35 * expected {
                out.push(Candidate {
                    centre: *c,
                    mass: a[2],
                    shared: true,
                });
            }
        }
    }
    out
}

/// A fast marker's smear peaks near the blob levels, so noise can cut it
/// in two: light blobs (under 3/4 of a marker) that touch, and together
/// weigh no more than a marker and a bit, are joined.
pub(super) fn join_fragments(blobs: &[Blob], expected: f64) -> Vec<Blob> {
    let mut out: Vec<Blob> = blobs.to_vec();
    let light = |b: &Blob| b.mass < 0.75 * expected && b.mass >= 0.1 * expected;
    let bbox = |b: &Blob| {
        b.pixels
            .iter()
            .fold([u16::MAX, u16::MAX, 0, 0], |r, &(x, y, _)| {
                [r[0].min(x), r[1].min(y), r[2].max(x), r[3].max(y)]
            })
    };
    loop {
        let mut join: Option<(usize, usize)> = None;
        'pairs: for i in 0..out.len() {
            if !light(&out[i]) {
                continue;
            }
            let bi = bbox(&out[i]);
            for j in i + 1..out.len() {
                if !light(&out[j]) || out[i].mass + out[j].mass > 1.35 * expected {
                    continue;
                }
                let bj = bbox(&out[j]);
                if bi[0] > bj[2] + 3 || bj[0] > bi[2] + 3 || bi[1] > bj[3] + 3 || bj[1] > bi[3] + 3
                {
                    continue;
                }
                let touch = out[i].pixels.iter().any(|&(x, y, _)| {
                    out[j]
                        .pixels
                        .iter()
                        .any(|&(u, v, _)| x.abs_diff(u) <= 2 && y.abs_diff(v) <= 2)
                });
                if touch {
                    join = Some((i, j));
                    break 'pairs;
                }
            }
        }
        let Some((i, j)) = join else {
            return out;
        };
        let b = out.swap_remove(j);
        let a = &mut out[i];
        let m = a.mass + b.mass;
        a.centre = [
            (a.centre[0] * a.mass + b.centre[0] * b.mass) / m,
            (a.centre[1] * a.mass + b.centre[1] * b.mass) / m,
        ];
        a.mass = m;
        a.pixels.extend(b.pixels);
        a.minor_sd_px = blob_shape(&a.pixels).2;
    }
}

/// Minimum-cost assignment of rows to distinct columns (`rows ≤ columns`),
/// the Hungarian method; returns each row's column.
pub(super) fn hungarian(cost: &[Vec<f64>]) -> Vec<usize> {
    let n = cost.len();
    let m = cost.first().map_or(0, |r| r.len());
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; m + 1]);
    let (mut p, mut way) = (vec![0usize; m + 1], vec![0usize; m + 1]);
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=m {
                if !used[j] {
                    let cur = cost[i0 - 1][j - 1] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![usize::MAX; n];
    for j in 1..=m {
        if p[j] != 0 {
            out[p[j] - 1] = j - 1;
        }
    }
    out
}

/// Marker pairs whose image distance a rigid body keeps (indices into
/// [`MARKED`]): the leg segments, the three pelvis markers, trunk and arm.
/// Their lengths are read off the first still frame, not assumed.
pub(super) const LINKS: [(usize, usize); 9] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (4, 3),
    (5, 3),
    (4, 5),
    (6, 3),
    (7, 6),
    (8, 7),
];
/// The leg chain outward from the hip: a coasted leg marker keeps its
/// segment length from its (already placed) parent.
pub(super) const LEG: [(usize, usize); 3] = [(2, 3), (1, 2), (0, 1)];
/// The pelvis cluster, rigid: hip, pelvis lower, pelvis upper.
pub(super) const PELVIS: [usize; 3] = [3, 4, 5];

/// A link is broken when its length is off by more than this: a wrong
/// assignment moves a marker by a marker spacing or more, while blur
/// shortens a rotating segment's mean length by well under 1 %.
pub(super) fn link_tolerance(len: f64) -> f64 {
    (0.1 * len).max(4.0)
}

/// The cost of leaving a marker unassigned: a candidate is taken only
/// within four of its prediction's sigmas (less the link errors).
pub(super) const MISS_COST: f64 = 16.0;

/// Per marker in one frame: centre, mass, shared.
pub(super) type Measurement = Option<([f64; 2], f64, bool)>;

/// One frame's assignment: candidates to markers by minimum total cost,
/// the normalised distance from the prediction plus the rigid links'
/// length errors against the partners' predictions (a marker may stay
/// unassigned at [`MISS_COST`]); then the links checked
/// between the assigned: of a broken link's two ends the one further from
/// its prediction is dropped.
pub(super) fn assign_frame(
    cands: &[Candidate],
    pred: &[[f64; 2]],
    gate: &[f64],
    sigma: &[f64],
    misses: &[usize],
    links: &[f64],
) -> Vec<Measurement> {
    let k = pred.len();
    let nc = cands.len();
    const BIG: f64 = 1e12;
    let near = |j: usize| -> Vec<usize> {
        if !pred[j][0].is_finite() {
            return Vec::new();
        }
        (0..nc)
            .filter(|&c| d2(pred[j], cands[c].centre).sqrt() <= gate[j])
            .collect()
    };
    let dist_cost = |j: usize, c: usize| (d2(pred[j], cands[c].centre).sqrt() / sigma[j]).powi(2);
    let link_cost = |li: usize, p: [f64; 2], q: [f64; 2], slack: usize| {
        let e = d2(p, q).sqrt() - links[li];
        (e / (link_tolerance(links[li]) * (1.0 + slack as f64))).powi(2)
    };

    // The pelvis markers first, jointly: they are closer together than a
    // frame's motion can be, so one by one the nearest blob is often a
    // neighbour's; as a rigid triple they are unambiguous.
    let mut pelvis: [Option<usize>; 3] = [None; 3];
    {
        let opts: Vec<Vec<Option<usize>>> = PELVIS
            .iter()
            .map(|&j| {
                let mut v: Vec<Option<usize>> = near(j).into_iter().map(Some).collect();
                v.push(None);
                v
            })
            .collect();
        // A full triple that keeps the rigid triangle (its sides 11, 19
        // and 23 px at 640×480 differ by more than this tolerance, so a
        // permutation cannot) is right whatever the predictions say: after
        // frames dropped unseen they are off by more than the spacing.
        let tight = |len: f64| (0.1 * len).max(2.5);
        let mut best_full: Option<([Option<usize>; 3], f64)> = None;
        for &a in opts[0].iter().flatten() {
            for &b in opts[1].iter().flatten() {
                for &c in opts[2].iter().flatten() {
                    if a == b || a == c || b == c {
                        continue;
                    }
                    let pick = [a, b, c];
                    let rigid = LINKS.iter().enumerate().all(|(li, &(x, y))| {
                        match (
                            PELVIS.iter().position(|&j| j == x),
                            PELVIS.iter().position(|&j| j == y),
                        ) {
                            (Some(ix), Some(iy)) => {
                                let d = d2(cands[pick[ix]].centre, cands[pick[iy]].centre).sqrt();
                                (d - links[li]).abs() <= tight(links[li])
                            }
                            _ => true,
                        }
                    });
                    if !rigid {
                        continue;
                    }
                    let cost: f64 = PELVIS
                        .iter()
                        .enumerate()
                        .map(|(i, &j)| dist_cost(j, pick[i]))
                        .sum();
                    if best_full.is_none_or(|b| cost < b.1) {
                        best_full = Some(([Some(a), Some(b), Some(c)], cost));
                    }
                }
            }
        }
        let mut best = f64::INFINITY;
        if let Some((pick, _)) = best_full {
            pelvis = pick;
            best = f64::NEG_INFINITY;
        }
        for &a in &opts[0] {
            for &b in &opts[1] {
                for &c in &opts[2] {
                    let pick = [a, b, c];
                    let used: Vec<usize> = pick.iter().flatten().copied().collect();
                    if (1..used.len()).any(|i| used[..i].contains(&used[i])) {
                        continue;
                    }
                    let mut cost = 0.0;
                    for (i, &j) in PELVIS.iter().enumerate() {
                        cost += pick[i].map_or(MISS_COST, |c| dist_cost(j, c));
                    }
                    for (li, &(x, y)) in LINKS.iter().enumerate() {
                        let (Some(ix), Some(iy)) = (
                            PELVIS.iter().position(|&j| j == x),
                            PELVIS.iter().position(|&j| j == y),
                        ) else {
                            continue;
                        };
                        if let (Some(cx), Some(cy)) = (pick[ix], pick[iy]) {
                            cost += link_cost(li, cands[cx].centre, cands[cy].centre, 0);
                        }
                    }
                    if cost < best {
                        best = cost;
                        pelvis = pick;
                    }
                }
            }
        }
    }
    let taken: Vec<usize> = pelvis.iter().flatten().copied().collect();
    // Where a partner is: its blob if the pelvis step took one, else its
    // prediction (with the slack its coasting earns).
    let partner = |o: usize| -> Option<([f64; 2], usize)> {
        if let Some(i) = PELVIS.iter().position(|&j| j == o)
            && let Some(c) = pelvis[i]
        {
            return Some((cands[c].centre, 0));
        }
        pred[o][0].is_finite().then_some((pred[o], misses[o]))
    };
    let cost: Vec<Vec<f64>> = (0..k)
        .map(|j| {
            let mut row = vec![BIG; nc + k];
            row[nc + j] = MISS_COST;
            if let Some(i) = PELVIS.iter().position(|&p| p == j) {
                // Settled above: its blob at no cost, or a miss.
                if let Some(c) = pelvis[i] {
                    row[c] = 0.0;
                }
                return row;
            }
            for c in near(j) {
                if taken.contains(&c) {
                    continue;
                }
                // Distances to the link partners should be their lengths:
                // this keeps a marker off its neighbour's blob when its own
                // is faint or hidden.
                let mut lc = 0.0;
                for (li, &(a, b)) in LINKS.iter().enumerate() {
                    let other = if a == j {
                        b
                    } else if b == j {
                        a
                    } else {
                        continue;
                    };
                    if let Some((q, slack)) = partner(other) {
                        lc += link_cost(li, cands[c].centre, q, slack);
                    }
                }
                row[c] = dist_cost(j, c) + lc;
            }
            row
        })
        .collect();
    let cols = hungarian(&cost);
    let mut out: Vec<Measurement> = (0..k)
        .map(|j| {
            let c = cols[j];
            (c < nc && cost[j][c] < BIG).then(|| (cands[c].centre, cands[c].mass, cands[c].shared))
        })
        .collect();
    loop {
        let mut worst: Option<(usize, f64)> = None;
        for (li, &(a, b)) in LINKS.iter().enumerate() {
            let (Some(pa), Some(pb)) = (out[a], out[b]) else {
                continue;
            };
            let err = (d2(pa.0, pb.0).sqrt() - links[li]).abs();
            if err > link_tolerance(links[li]) {
                let off = |j: usize, p: [f64; 2]| d2(p, pred[j]).sqrt() / sigma[j];
                let drop = if off(a, pa.0) >= off(b, pb.0) { a } else { b };
                let score = err / link_tolerance(links[li]);
                if worst.is_none_or(|w| score > w.1) {
                    worst = Some((drop, score));
                }
            }
        }
        match worst {
            Some((j, _)) => out[j] = None,
            None => break,
        }
    }
    out
}

/// Rotation and translation taking template points `q` onto `p` (two or
/// more pairs, least squares).
pub(super) fn rigid_fit(q: &[[f64; 2]], p: &[[f64; 2]]) -> ([f64; 2], [f64; 2], [f64; 2]) {
    let n = q.len() as f64;
    let cq = [
        q.iter().map(|v| v[0]).sum::<f64>() / n,
        q.iter().map(|v| v[1]).sum::<f64>() / n,
    ];
    let cp = [
        p.iter().map(|v| v[0]).sum::<f64>() / n,
        p.iter().map(|v| v[1]).sum::<f64>() / n,
    ];
    let (mut sc, mut ss) = (0.0, 0.0);
    for (a, b) in q.iter().zip(p) {
        let (x, y) = (a[0] - cq[0], a[1] - cq[1]);
        let (u, v) = (b[0] - cp[0], b[1] - cp[1]);
        sc += x * u + y * v;
        ss += x * v - y * u;
    }
    let th = ss.atan2(sc);
    (cq, cp, [th.cos(), th.sin()])
}

/// A marker placed from its chain's parent by link length: (marker, parent,
/// link index into [`LINKS`], least cosine between the segment and the
/// chain's direction). The leg hangs from the hip towards the feet (the
/// thigh behind the hip; a flexed knee or a pointed foot may turn the next
/// segment up to 120° from that), the trunk and arm towards the head.
pub(super) type ChainStep = (usize, usize, usize, f64);
pub(super) const LEG_CHAIN: [ChainStep; 3] = [(2, 3, 2, 0.0), (1, 2, 1, -0.5), (0, 1, 0, -0.5)];
pub(super) const ARM_CHAIN: [ChainStep; 3] = [(6, 3, 6, 0.7), (7, 6, 7, 0.3), (8, 7, 8, 0.3)];

/// Two placements of a chain whose costs differ by less than this are
/// ambiguous: neither is taken (a gap, not a guess).
pub(super) const AMBIGUOUS_COST: f64 = 2.0;

/// Re-places a chain from its first missing marker outwards by the rigid
/// links: each marker on a blob at its segment's length (within
/// [`link_tolerance`]) from its parent, pointing the chain's way, the blobs
/// the rest of the body took excluded (the markers further out are placed
/// afresh too: a marker that took its missing parent's blob is moved back).
/// The placement finding most markers at the least link error is taken if
/// it finds more than are known now, and only as far as it is clearly
/// better than the next best (else what the two agree on). Returns the new
/// tail: each marker with its candidate, or None (a gap).
#[allow(clippy::too_many_arguments)]
pub(super) fn place_chain(
    chain: &[ChainStep],
    cands: &[Candidate],
    used: &[bool],
    cand_of: &[Option<usize>],
    known: &[Option<[f64; 2]>],
    dir: [f64; 2],
    links: &[f64],
    pred: &[[f64; 2]],
    sigma: &[f64],
) -> Vec<(usize, Option<usize>)> {
    let Some(i) = (0..chain.len()).find(|&i| known[chain[i].0].is_none()) else {
        return Vec::new();
    };
    let Some(anchor) = known[chain[i].1] else {
        return Vec::new();
    };
    let tail = &chain[i..];
    let known_tail = tail.iter().filter(|t| known[t.0].is_some()).count();
    let mut free = used.to_vec();
    for t in tail {
        if let Some(c) = cand_of[t.0] {
            free[c] = false;
        }
    }
    type Ctx<'a> = (
        &'a [ChainStep],
        &'a [Candidate],
        &'a [bool],
        [f64; 2],
        &'a [f64],
        &'a [[f64; 2]],
        &'a [f64],
    );
    fn dfs(
        k: usize,
        from: [f64; 2],
        cost: f64,
        ctx: &Ctx,
        picks: &mut Vec<usize>,
        sols: &mut Vec<(usize, f64, Vec<usize>)>,
    ) {
        let (chain, cands, used, dir, links, pred, sigma) = *ctx;
        sols.push((picks.len(), cost, picks.clone()));
        if k == chain.len() || sols.len() > 4096 {
            return;
        }
        let (m, _, li, min_cos) = chain[k];
        let len = links[li];
        for (c, cand) in cands.iter().enumerate() {
            if used[c] || picks.contains(&c) {
                continue;
            }
            let p = cand.centre;
            let d = d2(from, p).sqrt();
            let e = (d - len) / link_tolerance(len);
            if e.abs() > 1.0 || d < 1e-9 {
                continue;
            }
            let cos = ((p[0] - from[0]) * dir[0] + (p[1] - from[1]) * dir[1]) / d;
            if cos < min_cos {
                continue;
            }
            // A weak pull towards the prediction, where there is one.
            let pc = if pred[m][0].is_finite() {
                (d2(p, pred[m]).sqrt() / (3.0 * sigma[m])).powi(2).min(1.0)
            } else {
                0.0
            };
            picks.push(c);
            dfs(k + 1, p, cost + e * e + pc, ctx, picks, sols);
            picks.pop();
        }
    }
    let mut sols = Vec::new();
    let ctx: Ctx = (tail, cands, &free, dir, links, pred, sigma);
    dfs(0, anchor, 0.0, &ctx, &mut Vec::new(), &mut sols);
    let most = sols.iter().map(|s| s.0).max().unwrap_or(0);
    if most <= known_tail {
        return Vec::new();
    }
    let mut best: Vec<&(usize, f64, Vec<usize>)> = sols.iter().filter(|s| s.0 == most).collect();
    best.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut take = best[0].2.clone();
    if let Some(r) = best.get(1)
        && r.1 < best[0].1 + AMBIGUOUS_COST
    {
        let agree = take.iter().zip(&r.2).take_while(|(x, y)| x == y).count();
        take.truncate(agree);
    }
    if take.len() <= known_tail {
        return Vec::new();
    }
    tail.iter()
        .enumerate()
        .map(|(n, t)| (t.0, take.get(n).copied()))
        .collect()
}
