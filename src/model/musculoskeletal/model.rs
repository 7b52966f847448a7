//! The musculoskeletal model as data: segments, joints and muscles read from
//! `assets/model/*.json` (like an AnyBody or OpenSim model file) and scaled
//! to the athlete. Code holds the mechanics; the numbers live in the file,
//! with their sources.

use crate::files::{StoreError, read_json};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const MODEL_SCHEMA: &str = "poolside.musculoskeletal-model";
pub const MODEL_VERSION: u32 = 1;
/// The default model, shipped in the repository and compiled in so the
/// binary works from any folder.
pub const DEFAULT_MODEL_JSON: &str = include_str!("../../../assets/model/uus_sagittal.json");

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Part {
    pub name: String,
    pub mass_fraction: f64,
    /// CoM in the segment frame (x anterior, y superior when standing), in
    /// units of the segment's length (or stature for the root).
    pub com: [f64; 2],
    /// Radius of gyration about the CoM, same units.
    pub r_gyration: f64,
    pub density_kg_m3: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentDef {
    pub name: String,
    pub parent: Option<String>,
    pub joint: Option<String>,
    /// Which kinematic segment drives it (crate::body::Segment names).
    pub kinematic_segment: String,
    /// Which measured length scales it.
    pub length: String,
    /// Its direction in the anatomical standing posture, degrees CCW from
    /// anterior (thigh −90, foot 0, trunk 90 …).
    pub standing_angle_deg: f64,
    /// Unit vector of the segment's long axis in its own frame (proximal to
    /// distal); the distal joint sits at `length · axis`.
    #[serde(default)]
    pub axis: Option<[f64; 2]>,
    pub parts: Vec<Part>,
    /// What path-point coordinates on this segment are measured in.
    #[serde(default)]
    pub point_unit: PointUnit,
    #[serde(default)]
    pub note: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PointUnit {
    /// Units of the segment's own length (limbs).
    #[default]
    Length,
    /// Units of stature (pelvis, trunk).
    Stature,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointDef {
    pub name: String,
    pub dof: String,
    /// d(child's absolute angle) / d(joint angle): +1 or −1.
    pub sign: f64,
    /// Whether muscles of the model act across it (the arms are held).
    pub actuated: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathPoint {
    pub segment: String,
    pub point: [f64; 2],
    #[serde(default)]
    pub source: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MuscleDef {
    pub name: String,
    pub side: String,
    pub groups: Vec<String>,
    pub region: String,
    pub max_isometric_force_n: f64,
    pub optimal_fibre_length_m: f64,
    pub tendon_slack_length_m: f64,
    pub pennation_rad: f64,
    pub max_contraction_velocity_lopt_per_s: f64,
    pub path: Vec<PathPoint>,
    #[serde(default)]
    pub source: String,
    /// The source model's optimal fibre length (calibrated for gait), m,
    /// at the model's reference stature; `optimal_fibre_length_m` is then
    /// its mapping onto the swimmer's range ([`RangeMapping`]).
    #[serde(default)]
    pub reference_optimal_fibre_length_m: Option<f64>,
    /// The source model's tendon slack length, m (see above).
    #[serde(default)]
    pub reference_tendon_slack_length_m: Option<f64>,
}

/// How the muscle–tendon lengths were mapped from the source model's
/// range of motion onto the swimmer's (Modenese et al. 2016): the joint
/// ranges (degrees, ISB signs) of both, sampled on a grid and paired by
/// their relative position in each range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RangeMapping {
    pub method: String,
    pub source: String,
    /// Per joint kind ("lumbar", "hip", "knee", "ankle"): [min, max] degrees
    /// over which the source model's parameters hold.
    pub reference_rom_deg: std::collections::BTreeMap<String, [f64; 2]>,
    pub reference_rom_source: String,
    /// The same joints over the swimmer's range.
    pub target_rom_deg: std::collections::BTreeMap<String, [f64; 2]>,
    pub target_rom_source: String,
    /// Grid points per joint (the grid is their product).
    pub grid_points_per_joint: usize,
    /// Muscles left as in their source (e.g. the trunk's, whose source
    /// range is not gait).
    #[serde(default)]
    pub unmapped: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelDef {
    pub schema: String,
    pub schema_version: u32,
    pub name: String,
    pub reference_stature_m: f64,
    pub strength_factor: f64,
    #[serde(default)]
    pub muscle_model: String,
    #[serde(default)]
    pub operating_range_mapping: Option<RangeMapping>,
    pub segments: Vec<SegmentDef>,
    pub joints: Vec<JointDef>,
    pub muscles: Vec<MuscleDef>,
}

/// Measured segment lengths the model is scaled to, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Lengths {
    pub stature_m: f64,
    pub hip_to_knee_m: f64,
    pub knee_to_ankle_m: f64,
    pub ankle_to_toe_m: f64,
    pub hip_to_shoulder_m: f64,
    pub shoulder_to_wrist_m: f64,
    pub wrist_to_fingertip_m: f64,
}

impl Lengths {
    pub fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "stature" => self.stature_m,
            "hip_to_knee" => self.hip_to_knee_m,
            "knee_to_ankle" => self.knee_to_ankle_m,
            "ankle_to_toe" => self.ankle_to_toe_m,
            "hip_to_shoulder" => self.hip_to_shoulder_m,
            "shoulder_to_wrist" => self.shoulder_to_wrist_m,
            "wrist_to_fingertip" => self.wrist_to_fingertip_m,
            _ => return None,
        })
    }

    pub fn from_swimmer(l: &crate::body::SegmentLengths, stature_m: f64) -> Self {
        Self {
            stature_m,
            hip_to_knee_m: l.thigh_m,
            knee_to_ankle_m: l.shank_m,
            ankle_to_toe_m: l.foot_m,
            hip_to_shoulder_m: l.trunk_m,
            shoulder_to_wrist_m: l.upper_arm_m + l.forearm_m,
            wrist_to_fingertip_m: l.hand_m,
        }
    }
}

/// One rigid segment of the scaled model.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub name: String,
    pub parent: Option<usize>,
    /// Index into `joints` of the joint to its parent.
    pub joint: Option<usize>,
    pub kinematic_segment: crate::body::Segment,
    pub standing_angle_rad: f64,
    pub length_m: f64,
    /// Distal joint position in the segment frame (for children).
    pub axis: [f64; 2],
    pub mass_kg: f64,
    pub com_m: [f64; 2],
    pub inertia_kg_m2: f64,
    /// Displaced water volume, m³ (eq. 4.2).
    pub volume_m3: f64,
    /// Where this segment's origin sits in its parent's frame.
    pub origin_in_parent_m: [f64; 2],
    pub point_unit: PointUnit,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Muscle {
    pub name: String,
    pub groups: Vec<String>,
    pub region: String,
    /// Scaled strength F0, newtons (strength factor included).
    pub f0_n: f64,
    pub l_opt_m: f64,
    pub l_ts_m: f64,
    pub pennation_rad: f64,
    pub v_max_m_s: f64,
    /// (body index, point in the body frame, metres).
    pub path: Vec<(usize, [f64; 2])>,
}

/// The model scaled to one athlete.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub name: String,
    pub bodies: Vec<Body>,
    pub joints: Vec<JointDef>,
    pub muscles: Vec<Muscle>,
    pub mass_kg: f64,
}

fn kin_segment(name: &str) -> Option<crate::body::Segment> {
    use crate::body::Segment as S;
    Some(match name {
        "foot" => S::Foot,
        "shank" => S::Shank,
        "thigh" => S::Thigh,
        "pelvis" => S::Pelvis,
        "trunk" => S::Trunk,
        "arm" => S::Arm,
        "hand" => S::Hand,
        _ => return None,
    })
}

impl ModelDef {
    pub fn default_model() -> Self {
        serde_json::from_str(DEFAULT_MODEL_JSON).expect("the shipped model file parses (tested)")
    }

    pub fn load(path: &Path) -> Result<Self, StoreError> {
        read_json(path, MODEL_SCHEMA, MODEL_VERSION, "musculoskeletal model")
    }

    /// Scales the model: lengths from the athlete's measured segments, masses
    /// from body mass, muscle geometry with its segment, strength by the
    /// model's strength factor times `strength_scale`.
    pub fn scale(
        &self,
        lengths: &Lengths,
        mass_kg: f64,
        strength_scale: f64,
    ) -> Result<Model, String> {
        let bad = |m: String| Err(m);
        if !(mass_kg > 0.0 && mass_kg.is_finite()) {
            return bad(format!("body mass must be positive, got {mass_kg} kg"));
        }
        let mut bodies: Vec<Body> = Vec::new();
        for s in &self.segments {
            let length_m = lengths
                .get(&s.length)
                .ok_or_else(|| format!("segment '{}': unknown length '{}'", s.name, s.length))?;
            if !(length_m > 0.0 && length_m.is_finite()) {
                return bad(format!(
                    "segment '{}': length {length_m} m is not usable",
                    s.name
                ));
            }
            let kinematic_segment = kin_segment(&s.kinematic_segment).ok_or_else(|| {
                format!(
                    "segment '{}': unknown kinematic segment '{}'",
                    s.name, s.kinematic_segment
                )
            })?;
            let parent = match &s.parent {
                None => None,
                Some(p) => Some(bodies.iter().position(|b| &b.name == p).ok_or_else(|| {
                    format!(
                        "segment '{}': parent '{p}' is missing or listed after it",
                        s.name
                    )
                })?),
            };
            let joint =
                match &s.joint {
                    None => None,
                    Some(j) => Some(self.joints.iter().position(|d| &d.name == j).ok_or_else(
                        || format!("segment '{}': joint '{j}' is not defined", s.name),
                    )?),
                };
            if parent.is_some() != joint.is_some() {
                return bad(format!(
                    "segment '{}': a child segment needs both a parent and a joint",
                    s.name
                ));
            }
            if s.parts.is_empty() {
                return bad(format!("segment '{}' has no mass parts", s.name));
            }
            let axis = s.axis.unwrap_or([0.0, 1.0]);
            let (mut m, mut cx, mut cy, mut vol) = (0.0, 0.0, 0.0, 0.0);
            for p in &s.parts {
                let pm = p.mass_fraction * mass_kg;
                m += pm;
                cx += pm * p.com[0] * length_m;
                cy += pm * p.com[1] * length_m;
                vol += pm / p.density_kg_m3;
            }
            let com = [cx / m, cy / m];
            // Parallel axes: each part's own inertia plus its offset.
            let inertia: f64 = s
                .parts
                .iter()
                .map(|p| {
                    let pm = p.mass_fraction * mass_kg;
                    let r = p.r_gyration * length_m;
                    let d2 = (p.com[0] * length_m - com[0]).powi(2)
                        + (p.com[1] * length_m - com[1]).powi(2);
                    pm * (r * r + d2)
                })
                .sum();
            let origin_in_parent_m = match parent {
                None => [0.0, 0.0],
                Some(pi) => {
                    let pb: &Body = &bodies[pi];
                    // Children of the root hang off its origin (the hip
                    // point); others off their parent's distal end.
                    if pb.parent.is_none() {
                        [0.0, 0.0]
                    } else {
                        [pb.axis[0] * pb.length_m, pb.axis[1] * pb.length_m]
                    }
                }
            };
            bodies.push(Body {
                name: s.name.clone(),
                parent,
                joint,
                kinematic_segment,
                standing_angle_rad: s.standing_angle_deg.to_radians(),
                length_m,
                axis,
                mass_kg: m,
                com_m: com,
                inertia_kg_m2: inertia,
                volume_m3: vol,
                origin_in_parent_m,
                point_unit: s.point_unit,
            });
        }
        if bodies.iter().filter(|b| b.parent.is_none()).count() != 1 {
            return bad("the model needs exactly one root segment".into());
        }
        let mut muscles = Vec::new();
        for md in &self.muscles {
            if md.path.len() < 2 {
                return bad(format!(
                    "muscle '{}' needs at least an origin and an insertion",
                    md.name
                ));
            }
            for (what, v) in [
                ("max isometric force", md.max_isometric_force_n),
                ("optimal fibre length", md.optimal_fibre_length_m),
                (
                    "max contraction velocity",
                    md.max_contraction_velocity_lopt_per_s,
                ),
            ] {
                if !(v > 0.0 && v.is_finite()) {
                    return bad(format!(
                        "muscle '{}': {what} must be positive, got {v}",
                        md.name
                    ));
                }
            }
            let mut path = Vec::new();
            for p in &md.path {
                let bi = bodies
                    .iter()
                    .position(|b| b.name == p.segment)
                    .ok_or_else(|| {
                        format!(
                            "muscle '{}': segment '{}' is missing from the model",
                            md.name, p.segment
                        )
                    })?;
                let b = &bodies[bi];
                let unit = match b.point_unit {
                    PointUnit::Stature => lengths.stature_m,
                    PointUnit::Length => b.length_m,
                };
                path.push((bi, [p.point[0] * unit, p.point[1] * unit]));
            }
            // Fibre and tendon lengths scale with the athlete's size.
            let geometric = lengths.stature_m / self.reference_stature_m;
            muscles.push(Muscle {
                name: md.name.clone(),
                groups: md.groups.clone(),
                region: md.region.clone(),
                f0_n: md.max_isometric_force_n * self.strength_factor * strength_scale,
                l_opt_m: md.optimal_fibre_length_m * geometric,
                l_ts_m: md.tendon_slack_length_m * geometric,
                pennation_rad: md.pennation_rad,
                v_max_m_s: md.max_contraction_velocity_lopt_per_s
                    * md.optimal_fibre_length_m
                    * geometric,
                path,
            });
        }
        Ok(Model {
            name: self.name.clone(),
            bodies,
            joints: self.joints.clone(),
            muscles,
            mass_kg,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::SegmentLengths;

    fn lengths() -> Lengths {
        Lengths::from_swimmer(&SegmentLengths::from_height(1.82), 1.82)
    }

    #[test]
    fn shipped_model_scales_and_sums_to_the_body_mass() {
        let m = ModelDef::default_model()
            .scale(&lengths(), 84.0, 1.0)
            .unwrap();
        let total: f64 = m.bodies.iter().map(|b| b.mass_kg).sum();
        assert!((total - 84.0).abs() < 1e-9, "{total}");
        assert!(m.muscles.len() >= 30);
        // Body density near water's: a swimmer nearly floats.
        let vol: f64 = m.bodies.iter().map(|b| b.volume_m3).sum();
        let density = total / vol;
        assert!((1000.0..1100.0).contains(&density), "{density}");
        // The thigh's CoM is 41 % down from the hip.
        let thigh = m.bodies.iter().find(|b| b.name == "thigh_r").unwrap();
        assert!((thigh.com_m[1] + 0.4095 * thigh.length_m).abs() < 1e-12);
    }

    #[test]
    fn a_model_with_a_missing_segment_is_a_clear_error() {
        let mut d = ModelDef::default_model();
        d.segments.retain(|s| s.name != "shank_r");
        let e = d.scale(&lengths(), 84.0, 1.0).unwrap_err();
        assert!(e.contains("shank_r"), "{e}");
        let mut d = ModelDef::default_model();
        d.muscles[0].max_isometric_force_n = -1.0;
        assert!(
            d.scale(&lengths(), 84.0, 1.0)
                .unwrap_err()
                .contains("max isometric force")
        );
        assert!(
            ModelDef::default_model()
                .scale(&lengths(), f64::NAN, 1.0)
                .is_err()
        );
    }

    #[test]
    fn model_file_errors_are_clear() {
        let d = std::env::temp_dir().join(format!("poolside-model-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("m.json");
        std::fs::write(
            &p,
            "{\"schema\":\"poolside.musculoskeletal-model\",\"schema_version\":1}",
        )
        .unwrap();
        assert!(
            ModelDef::load(&p)
                .unwrap_err()
                .to_string()
                .contains("not valid JSON")
        );
        std::fs::write(&p, DEFAULT_MODEL_JSON).unwrap();
        assert_eq!(ModelDef::load(&p).unwrap(), ModelDef::default_model());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
