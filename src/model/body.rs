//! The body for Lighthill's model: the depth profile `s(a)` along the body
//! in the UUS posture (arms overhead, ankles together; thesis §4.3.1), from
//! a data file (`assets/body/default_body.json`, with its sources), scaled
//! by height, and the body split into strips per segment (§4.4, eq. 4.12).

use super::lighthill::Segment;
use crate::body::SegmentLengths;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use thiserror::Error;

pub const BODY_SCHEMA: &str = "poolside.body";
/// Version 2 adds named breadths from a survey or a measurement, combined
/// into the profile by `sum` (version 1 files, explicit `breadth_m` nodes,
/// still read).
pub const BODY_VERSION: u32 = 2;
/// The default body file, compiled in (the same file as in `assets/`).
pub const DEFAULT_BODY_JSON: &str = include_str!("../../assets/body/default_body.json");

/// The seven segments of the thesis's strip model, from the toes.
pub const SEGMENTS: [&str; 7] = [
    "foot",
    "shank",
    "thigh",
    "trunk",
    "upper_arm",
    "forearm",
    "hand",
];

#[derive(Debug, Clone, PartialEq, Error)]
pub enum BodyError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("body file: {0}")]
    Parse(String),
    #[error("body file: {0}")]
    Invalid(String),
}

/// One body breadth (a survey mean or the athlete's measurement) and how it
/// goes with stature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Breadth {
    /// The breadth at `at_stature_m`, m.
    pub breadth_m: f64,
    /// The stature the breadth belongs to (the survey's mean, or the
    /// measured athlete's), m.
    pub at_stature_m: f64,
    /// d(breadth)/d(stature), dimensionless: the survey's least-squares
    /// line on stature. Absent: the breadth scales in proportion to
    /// stature (a measured athlete's, or the thesis's rule).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_stature: Option<f64>,
    #[serde(default)]
    pub what: String,
    #[serde(default)]
    pub source: String,
}

impl Breadth {
    /// The breadth for an athlete of `height_m`.
    pub fn at(&self, height_m: f64) -> f64 {
        match self.per_stature {
            Some(k) => (self.breadth_m + k * (height_m - self.at_stature_m)).max(0.0),
            None => self.breadth_m * height_m / self.at_stature_m,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BreadthNode {
    pub segment: String,
    /// Along the segment from its toe-side end, 0..1.
    pub fraction: f64,
    /// An explicit breadth at `reference_stature_m` (version 1 files),
    /// scaled in proportion to height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub breadth_m: Option<f64>,
    /// Or the sum of named breadths times their counts, for the posture
    /// (thesis §4.3.1): e.g. `[["foot", 2]]` for both feet side by side.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sum: Vec<(String, f64)>,
    #[serde(default)]
    pub what: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyModel {
    pub schema: String,
    pub schema_version: u32,
    pub name: String,
    #[serde(default)]
    pub notes: Vec<String>,
    #[serde(default)]
    pub sources: Vec<String>,
    pub reference_stature_m: f64,
    pub toe_to_shoulder_over_stature: f64,
    pub segment_length_over_stature: BTreeMap<String, f64>,
    pub elbow_ratio: f64,
    pub strips: BTreeMap<String, usize>,
    /// Named breadths the profile's `sum` nodes refer to.
    #[serde(default)]
    pub breadths: BTreeMap<String, Breadth>,
    pub breadth_profile: Vec<BreadthNode>,
}

/// The body as strips: points along `a` (joints included), the depth at
/// each, and the segments over them.
#[derive(Debug, Clone, PartialEq)]
pub struct StripBody {
    /// Parametric positions of the strip ends, m from the toe tip.
    pub a_m: Vec<f64>,
    pub depth_m: Vec<f64>,
    pub segments: Vec<Segment>,
    /// `a` of the joints: toe tip, ankle, knee, hip, shoulder, elbow, wrist,
    /// finger tips.
    pub joint_a_m: [f64; 8],
}

impl BodyModel {
    pub fn default_model() -> Self {
        Self::parse(DEFAULT_BODY_JSON).expect("the compiled-in default body file is valid")
    }

    pub fn parse(text: &str) -> Result<Self, BodyError> {
        let b: BodyModel =
            serde_json::from_str(text).map_err(|e| BodyError::Parse(e.to_string()))?;
        b.validate()?;
        Ok(b)
    }

    pub fn load(path: &Path) -> Result<Self, BodyError> {
        let text = std::fs::read_to_string(path).map_err(|e| BodyError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::parse(&text)
    }

    pub fn validate(&self) -> Result<(), BodyError> {
        let bad = |m: String| Err(BodyError::Invalid(m));
        if self.schema != BODY_SCHEMA {
            return bad(format!(
                "schema is '{}', expected {BODY_SCHEMA}",
                self.schema
            ));
        }
        if self.schema_version > BODY_VERSION {
            return bad(format!(
                "schema_version {} is newer than this poolside reads ({BODY_VERSION})",
                self.schema_version
            ));
        }
        if !(self.reference_stature_m > 0.5 && self.reference_stature_m < 3.0) {
            return bad("reference_stature_m must be a plausible stature".into());
        }
        if !(self.toe_to_shoulder_over_stature > 0.3 && self.toe_to_shoulder_over_stature <= 1.2) {
            return bad("toe_to_shoulder_over_stature must be in 0.3..1.2".into());
        }
        if !(self.elbow_ratio > 0.05 && self.elbow_ratio < 0.95) {
            return bad("elbow_ratio must be in 0.05..0.95".into());
        }
        for s in SEGMENTS {
            match self.strips.get(s) {
                Some(&n) if (1..=100).contains(&n) => {}
                _ => return bad(format!("strips.{s} must be 1..100")),
            }
            match self.segment_length_over_stature.get(s) {
                Some(&f) if f > 0.0 && f < 1.0 => {}
                _ => return bad(format!("segment_length_over_stature.{s} must be in 0..1")),
            }
        }
        for (name, b) in &self.breadths {
            if !(b.breadth_m.is_finite() && b.breadth_m > 0.0 && b.breadth_m < 1.0) {
                return bad(format!("breadths.{name}: breadth_m must be in (0, 1) m"));
            }
            if !(b.at_stature_m > 0.5 && b.at_stature_m < 3.0) {
                return bad(format!(
                    "breadths.{name}: at_stature_m must be a plausible stature"
                ));
            }
            if let Some(k) = b.per_stature
                && !(k.is_finite() && k.abs() < 1.0)
            {
                return bad(format!("breadths.{name}: per_stature must be in (-1, 1)"));
            }
        }
        if self.breadth_profile.len() < 2 {
            return bad("breadth_profile needs at least two nodes".into());
        }
        let mut last = f64::NEG_INFINITY;
        for (i, n) in self.breadth_profile.iter().enumerate() {
            let Some(k) = SEGMENTS.iter().position(|s| *s == n.segment) else {
                return bad(format!(
                    "breadth_profile[{i}]: unknown segment '{}'",
                    n.segment
                ));
            };
            if !(0.0..=1.0).contains(&n.fraction) {
                return bad(format!("breadth_profile[{i}]: fraction must be 0..1"));
            }
            match (n.breadth_m, n.sum.is_empty()) {
                (Some(b), true) => {
                    if !(b.is_finite() && (0.0..2.0).contains(&b)) {
                        return bad(format!("breadth_profile[{i}]: breadth_m must be 0..2 m"));
                    }
                }
                (None, false) => {
                    for (name, count) in &n.sum {
                        if !self.breadths.contains_key(name) {
                            return bad(format!("breadth_profile[{i}]: no breadth named '{name}'"));
                        }
                        if !(count.is_finite() && *count > 0.0 && *count <= 10.0) {
                            return bad(format!(
                                "breadth_profile[{i}]: count of '{name}' must be in (0, 10]"
                            ));
                        }
                    }
                }
                _ => {
                    return bad(format!(
                        "breadth_profile[{i}]: give either breadth_m or sum"
                    ));
                }
            }
            let pos = k as f64 + n.fraction;
            if pos < last {
                return bad(format!(
                    "breadth_profile[{i}]: nodes must run from the toes to the finger tips"
                ));
            }
            last = pos;
        }
        Ok(())
    }

    /// Segment lengths from stature alone (e.g. for IMU input without a
    /// measured body).
    pub fn lengths_from_height(&self, height_m: f64) -> SegmentLengths {
        let f = |s: &str| self.segment_length_over_stature[s] * height_m;
        SegmentLengths {
            foot_m: f("foot"),
            shank_m: f("shank"),
            thigh_m: f("thigh"),
            trunk_m: f("trunk"),
            upper_arm_m: f("upper_arm"),
            forearm_m: f("forearm"),
            hand_m: f("hand"),
            pelvis_marker_m: 0.07 * height_m,
        }
    }

    /// Breadth at `a` (m from the toe tip): the profile's nodes placed on
    /// the athlete's segments, linear between them (the thesis's magenta
    /// line), scaled by height; held flat beyond the end nodes.
    pub fn depth_at(&self, a_m: f64, joint_a_m: &[f64; 8], height_m: f64) -> f64 {
        let nodes: Vec<(f64, f64)> = self
            .breadth_profile
            .iter()
            .map(|n| {
                let s = SEGMENTS.iter().position(|x| *x == n.segment).unwrap_or(0);
                let a = joint_a_m[s] + n.fraction * (joint_a_m[s + 1] - joint_a_m[s]);
                (a, self.node_breadth(n, height_m))
            })
            .collect();
        if a_m <= nodes[0].0 {
            return nodes[0].1;
        }
        for w in nodes.windows(2) {
            let ((a0, b0), (a1, b1)) = (w[0], w[1]);
            if a_m <= a1 {
                if a1 - a0 <= 1e-12 {
                    return b1;
                }
                return b0 + (a_m - a0) / (a1 - a0) * (b1 - b0);
            }
        }
        nodes[nodes.len() - 1].1
    }

    /// A profile node's breadth for an athlete of `height_m`, m.
    pub fn node_breadth(&self, n: &BreadthNode, height_m: f64) -> f64 {
        match n.breadth_m {
            Some(b) => b * height_m / self.reference_stature_m,
            None => n
                .sum
                .iter()
                .map(|(name, count)| {
                    count * self.breadths.get(name).map_or(0.0, |b| b.at(height_m))
                })
                .sum(),
        }
    }

    /// The body with some named breadths replaced by the athlete's
    /// measurements (m, at the athlete's `stature_m`; they then scale in
    /// proportion to height). Unknown names and implausible values are
    /// errors.
    pub fn with_measured_breadths(
        &self,
        stature_m: f64,
        measured: &BTreeMap<String, f64>,
    ) -> Result<Self, BodyError> {
        let mut b = self.clone();
        for (name, &v) in measured {
            let Some(e) = b.breadths.get_mut(name) else {
                return Err(BodyError::Invalid(format!("no breadth named '{name}'")));
            };
            e.breadth_m = v;
            e.at_stature_m = stature_m;
            e.per_stature = None;
            e.source = format!("measured on the athlete (stature {stature_m} m)");
        }
        if !measured.is_empty() {
            b.name = format!("{} (measured breadths)", self.name);
        }
        b.validate()?;
        Ok(b)
    }

    /// Writes the body file (pretty JSON).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The strip body for these segment lengths: each segment split into its
    /// number of equal strips.
    pub fn strip_body(&self, l: &SegmentLengths, height_m: f64) -> StripBody {
        let seg_len = l.along_body_m();
        let mut joint_a_m = [0.0; 8];
        for i in 0..7 {
            joint_a_m[i + 1] = joint_a_m[i] + seg_len[i];
        }
        let mut a_m = vec![0.0];
        let mut segments = Vec::new();
        for (i, name) in SEGMENTS.iter().enumerate() {
            let n = self.strips[*name];
            let first = a_m.len() - 1;
            for k in 1..=n {
                a_m.push(joint_a_m[i] + seg_len[i] * k as f64 / n as f64);
            }
            segments.push(Segment::new(name, first, a_m.len() - 1));
        }
        let depth_m = a_m
            .iter()
            .map(|&a| self.depth_at(a, &joint_a_m, height_m))
            .collect();
        StripBody {
            a_m,
            depth_m,
            segments,
            joint_a_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_body_loads_and_strips() {
        let b = BodyModel::default_model();
        assert!(!b.sources.is_empty());
        let l = b.lengths_from_height(1.82);
        let s = b.strip_body(&l, 1.82);
        assert_eq!(s.a_m.len(), 1 + 4 + 5 + 5 + 6 + 3 + 3 + 3);
        assert_eq!(s.segments.len(), 7);
        assert_eq!(s.segments[0].first_point, 0);
        assert_eq!(s.segments[6].last_point, s.a_m.len() - 1);
        // Joints are strip ends.
        for j in s.joint_a_m {
            assert!(s.a_m.iter().any(|a| (a - j).abs() < 1e-12));
        }
        // Both feet at the toe tip, the survey's foot breadth on its line
        // on stature: 101.86 mm + 0.0344 (1820 − 1756.2) mm, twice.
        let foot = 2.0 * (0.10186 + 0.0344 * (1.82 - 1.7562));
        assert!((s.depth_m[0] - foot).abs() < 1e-12, "{}", s.depth_m[0]);
        let total: f64 = b.segment_length_over_stature.values().sum();
        assert!(total > 1.2 && total < 1.4);
        let ts: f64 = ["foot", "shank", "thigh", "trunk"]
            .iter()
            .map(|s| b.segment_length_over_stature[*s])
            .sum();
        assert!((ts - b.toe_to_shoulder_over_stature).abs() < 1e-9);
    }

    /// Every breadth has a published source; at the survey's mean stature
    /// the posture's nodes are the survey's means combined as the thesis
    /// combines them (legs add, neck plus both upper arms).
    #[test]
    fn default_breadths_are_sourced_and_combined_for_the_posture() {
        let b = BodyModel::default_model();
        assert!(b.breadths.len() >= 10);
        for (name, x) in &b.breadths {
            assert!(
                x.source.contains("NATICK/TR-15/007") && !x.what.is_empty(),
                "{name}: {}",
                x.source
            );
        }
        let h = b.breadths["foot"].at_stature_m;
        let node = |seg: &str, f: f64| {
            let n = b
                .breadth_profile
                .iter()
                .find(|n| n.segment == seg && (n.fraction - f).abs() < 1e-9)
                .unwrap();
            b.node_breadth(n, h)
        };
        assert!((node("foot", 1.0) - 2.0 * 0.07478).abs() < 1e-12);
        assert!((node("thigh", 1.0) - 0.34573).abs() < 1e-12);
        assert!((node("upper_arm", 0.27) - (0.12658 + 2.0 * 0.114)).abs() < 1e-12);
        assert!(b.breadth_profile.iter().all(|n| n.breadth_m.is_none()));
    }

    /// Measured breadths replace the survey's and scale in proportion to
    /// height from the athlete's stature; bad names and values are errors.
    #[test]
    fn measured_breadths_replace_the_survey() {
        let b = BodyModel::default_model();
        let mut m = BTreeMap::new();
        m.insert("foot".to_string(), 0.11);
        let mb = b.with_measured_breadths(1.90, &m).unwrap();
        let l = mb.lengths_from_height(1.90);
        assert!((mb.strip_body(&l, 1.90).depth_m[0] - 0.22).abs() < 1e-12);
        assert!((mb.breadths["foot"].at(1.71) - 0.11 * 0.9).abs() < 1e-12);
        assert_eq!(mb.breadths["ankle"], b.breadths["ankle"]);
        // Round trip through the file format.
        assert_eq!(BodyModel::parse(&mb.to_json()).unwrap(), mb);
        m.insert("tail".to_string(), 0.1);
        assert!(b.with_measured_breadths(1.9, &m).is_err());
        let mut m = BTreeMap::new();
        m.insert("hip".to_string(), -0.3);
        assert!(b.with_measured_breadths(1.9, &m).is_err());
    }

    /// The sensitivity table of docs/body.md: the change of mean thrust T̄,
    /// useful work W_O, muscle work W_M and efficiency η_P per +10 % of each
    /// breadth, on the t1 virtual swimmer (10 kicks, true points). Run with
    /// `cargo test --lib body::tests::breadth_sensitivity -- --nocapture`.
    /// Check against Lighthill (1971): for given kinematics the mean thrust
    /// depends on the added mass at the trailing edge only (the momentum
    /// term averages to nearly nothing over whole kicks), m(0) ∝ s(0)², so
    /// +10 % foot breadth (the toe-tip node) gives +21 % T̄, and the other
    /// breadths change T̄ by under 1 % (W_O = ∫ T U dt weights T by the
    /// varying speed, so the whole body's momentum term does not cancel in
    /// it).
    #[test]
    fn breadth_sensitivity() {
        use crate::sim::swimmer::Technique;
        let run = |body: BodyModel| {
            let mut input = crate::bench::synthetic_solve_input_for(10, Technique::T1);
            input.body = body;
            let out = crate::model::chain::solve_chain(&input).unwrap();
            let wm = out.muscles.as_ref().map_or(f64::NAN, |m| m.muscle_work_j);
            (
                out.lighthill.mean_thrust_n,
                out.lighthill.work_out_j,
                wm,
                out.propulsive_efficiency.unwrap_or(f64::NAN),
            )
        };
        let base_body = BodyModel::default_model();
        let base = run(base_body.clone());
        println!(
            "baseline t1: T̄ {:.1} N, W_O {:.0} J, W_M {:.0} J, η_P {:.3}",
            base.0, base.1, base.2, base.3
        );
        println!("| breadth (+10 %) | ΔT̄ | ΔW_O | ΔW_M | Δη_P |");
        println!("| --- | --- | --- | --- | --- |");
        let pc = |a: f64, b: f64| 100.0 * (a / b - 1.0);
        for name in base_body.breadths.keys() {
            let mut b = base_body.clone();
            b.breadths.get_mut(name).unwrap().breadth_m *= 1.1;
            if let Some(k) = b.breadths.get_mut(name).unwrap().per_stature.as_mut() {
                *k *= 1.1;
            }
            let r = run(b);
            println!(
                "| {name} | {:+.2} % | {:+.2} % | {:+.2} % | {:+.2} % |",
                pc(r.0, base.0),
                pc(r.1, base.1),
                pc(r.2, base.2),
                pc(r.3, base.3)
            );
            if name == "foot" {
                assert!(
                    (pc(r.0, base.0) - 21.0).abs() < 1.0,
                    "foot: {}",
                    pc(r.0, base.0)
                );
            } else {
                assert!(pc(r.0, base.0).abs() < 1.0, "{name}: {}", pc(r.0, base.0));
            }
        }
    }

    #[test]
    fn bad_body_files_are_errors() {
        assert!(BodyModel::parse("{").is_err());
        let mut v: serde_json::Value = serde_json::from_str(DEFAULT_BODY_JSON).unwrap();
        v["strips"]["foot"] = 0.into();
        assert!(BodyModel::parse(&v.to_string()).is_err());
        let mut v: serde_json::Value = serde_json::from_str(DEFAULT_BODY_JSON).unwrap();
        v["breadth_profile"][0]["segment"] = "tail".into();
        assert!(BodyModel::parse(&v.to_string()).is_err());
        let mut v: serde_json::Value = serde_json::from_str(DEFAULT_BODY_JSON).unwrap();
        v["schema_version"] = 9.into();
        let e = BodyModel::parse(&v.to_string()).unwrap_err().to_string();
        assert!(e.contains("newer"), "{e}");
    }
}
