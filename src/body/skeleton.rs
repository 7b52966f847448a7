//! Joints, landmarks, segments and their angles: the forward kinematics
//! shared by the virtual swimmer, the video kinematics, the IMU angles and
//! the musculoskeletal model.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The joints whose angles drive the swimmer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Joint {
    Ankle,
    Knee,
    Hip,
    PelvisThorax,
    PelvicPitch,
    Shoulder,
    Wrist,
}

impl Joint {
    pub const ALL: [Joint; 7] = [
        Joint::Ankle,
        Joint::Knee,
        Joint::Hip,
        Joint::PelvisThorax,
        Joint::PelvicPitch,
        Joint::Shoulder,
        Joint::Wrist,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Joint::Ankle => "ankle",
            Joint::Knee => "knee",
            Joint::Hip => "hip",
            Joint::PelvisThorax => "pelvis_thorax",
            Joint::PelvicPitch => "pelvic_pitch",
            Joint::Shoulder => "shoulder",
            Joint::Wrist => "wrist",
        }
    }
}

/// The digitised points of thesis section 4.2 (and the elbow).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Landmark {
    ToeTip,
    Ankle,
    Knee,
    Hip,
    PelvisLower,
    PelvisUpper,
    Shoulder,
    Elbow,
    Wrist,
    Fingertip,
}

impl Landmark {
    pub const ALL: [Landmark; 10] = [
        Landmark::ToeTip,
        Landmark::Ankle,
        Landmark::Knee,
        Landmark::Hip,
        Landmark::PelvisLower,
        Landmark::PelvisUpper,
        Landmark::Shoulder,
        Landmark::Elbow,
        Landmark::Wrist,
        Landmark::Fingertip,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Landmark::ToeTip => "toe_tip",
            Landmark::Ankle => "ankle",
            Landmark::Knee => "knee",
            Landmark::Hip => "hip",
            Landmark::PelvisLower => "pelvis_lower",
            Landmark::PelvisUpper => "pelvis_upper",
            Landmark::Shoulder => "shoulder",
            Landmark::Elbow => "elbow",
            Landmark::Wrist => "wrist",
            Landmark::Fingertip => "fingertip",
        }
    }
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Segments whose orientation the IMUs see.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Segment {
    Foot,
    Shank,
    Thigh,
    Pelvis,
    Trunk,
    Arm,
    Hand,
}

/// Segment lengths, metres (joint centre to joint centre).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SegmentLengths {
    /// Ankle to toe tip.
    pub foot_m: f64,
    pub shank_m: f64,
    pub thigh_m: f64,
    /// Hip to shoulder.
    pub trunk_m: f64,
    pub upper_arm_m: f64,
    pub forearm_m: f64,
    /// Wrist to fingertip.
    pub hand_m: f64,
    /// Distance between the two pelvis markers.
    pub pelvis_marker_m: f64,
}

impl SegmentLengths {
    /// The seven segments from the toes to the fingertips: foot, shank,
    /// thigh, trunk, upper arm, forearm, hand.
    pub fn along_body_m(&self) -> [f64; 7] {
        [
            self.foot_m,
            self.shank_m,
            self.thigh_m,
            self.trunk_m,
            self.upper_arm_m,
            self.forearm_m,
            self.hand_m,
        ]
    }

    /// Lengths as fractions of stature after de Leva (1996) male segment
    /// lengths (1741 mm stature): thigh 422 mm, shank 434 mm, upper arm
    /// 282 mm, forearm 269 mm; foot is ankle centre to pointed toe tip,
    /// trunk is hip joint to shoulder joint.
    pub fn from_height(height_m: f64) -> Self {
        Self {
            foot_m: 0.118 * height_m,
            shank_m: 0.2493 * height_m,
            thigh_m: 0.2425 * height_m,
            trunk_m: 0.300 * height_m,
            upper_arm_m: 0.1618 * height_m,
            forearm_m: 0.1545 * height_m,
            hand_m: 0.108 * height_m,
            pelvis_marker_m: 0.07 * height_m,
        }
    }
}

/// Joint angles at one instant, radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointAngles {
    pub ankle: f64,
    pub knee: f64,
    pub hip: f64,
    pub pelvis_thorax: f64,
    pub pelvic_pitch: f64,
    pub shoulder: f64,
    pub wrist: f64,
}

impl JointAngles {
    pub fn set(&mut self, j: Joint, v: f64) {
        match j {
            Joint::Ankle => self.ankle = v,
            Joint::Knee => self.knee = v,
            Joint::Hip => self.hip = v,
            Joint::PelvisThorax => self.pelvis_thorax = v,
            Joint::PelvicPitch => self.pelvic_pitch = v,
            Joint::Shoulder => self.shoulder = v,
            Joint::Wrist => self.wrist = v,
        }
    }

    pub fn get(&self, j: Joint) -> f64 {
        match j {
            Joint::Ankle => self.ankle,
            Joint::Knee => self.knee,
            Joint::Hip => self.hip,
            Joint::PelvisThorax => self.pelvis_thorax,
            Joint::PelvicPitch => self.pelvic_pitch,
            Joint::Shoulder => self.shoulder,
            Joint::Wrist => self.wrist,
        }
    }
}

/// Absolute segment directions in the anatomical frame (radians, CCW from
/// anterior), proximal to distal away from the hip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentAngles {
    pub foot: f64,
    pub shank: f64,
    pub thigh: f64,
    /// Lower to upper pelvis marker.
    pub pelvis: f64,
    pub trunk: f64,
    pub arm: f64,
    pub hand: f64,
}

impl SegmentAngles {
    pub fn get(&self, s: Segment) -> f64 {
        match s {
            Segment::Foot => self.foot,
            Segment::Shank => self.shank,
            Segment::Thigh => self.thigh,
            Segment::Pelvis => self.pelvis,
            Segment::Trunk => self.trunk,
            Segment::Arm => self.arm,
            Segment::Hand => self.hand,
        }
    }

    /// The same segment's inclination in the global (x, z) frame: the prone
    /// mapping turns anatomical angles by −90°.
    pub fn global(&self, s: Segment) -> f64 {
        self.get(s) - PI / 2.0
    }
}

/// Forward kinematics shared by the swimmer and the video kinematics:
/// absolute segment angles from joint angles.
pub fn segment_angles(j: &JointAngles) -> SegmentAngles {
    // Pelvic pitch (anterior tilt positive) rotates the pelvis clockwise.
    let pelvis = PI / 2.0 - j.pelvic_pitch;
    let thigh = j.hip + pelvis - PI;
    let shank = thigh - j.knee;
    let foot = j.ankle + shank + PI / 2.0;
    let trunk = pelvis - j.pelvis_thorax;
    let arm = j.shoulder + trunk - PI;
    let hand = arm + j.wrist;
    SegmentAngles {
        foot,
        shank,
        thigh,
        pelvis,
        trunk,
        arm,
        hand,
    }
}

/// The inverse of [`segment_angles`]: joint angles from segment directions.
pub fn joint_angles_from_segments(s: &SegmentAngles) -> JointAngles {
    let wrap = |a: f64| (a + PI).rem_euclid(2.0 * PI) - PI;
    JointAngles {
        pelvic_pitch: wrap(PI / 2.0 - s.pelvis),
        hip: wrap(s.thigh - s.pelvis + PI),
        knee: wrap(s.thigh - s.shank),
        ankle: wrap(s.foot - s.shank - PI / 2.0),
        pelvis_thorax: wrap(s.pelvis - s.trunk),
        shoulder: wrap(s.arm - s.trunk + PI).rem_euclid(2.0 * PI),
        wrist: wrap(s.hand - s.arm),
    }
}

/// Positions of every landmark relative to the hip in the anatomical frame.
pub fn landmarks_anatomical(l: &SegmentLengths, s: &SegmentAngles) -> [[f64; 2]; 10] {
    let dir = |a: f64| [a.cos(), a.sin()];
    let add = |p: [f64; 2], d: [f64; 2], k: f64| [p[0] + k * d[0], p[1] + k * d[1]];
    let hip = [0.0, 0.0];
    let knee = add(hip, dir(s.thigh), l.thigh_m);
    let ankle = add(knee, dir(s.shank), l.shank_m);
    let toe = add(ankle, dir(s.foot), l.foot_m);
    // Pelvis markers on the side of the suit, 5 cm posterior of the hip
    // centre along the pelvis axis.
    let back = add(hip, dir(s.pelvis - PI / 2.0), -0.05);
    let pelvis_lower = add(back, dir(s.pelvis), -0.3 * l.pelvis_marker_m);
    let pelvis_upper = add(back, dir(s.pelvis), 0.7 * l.pelvis_marker_m);
    let shoulder = add(hip, dir(s.trunk), l.trunk_m);
    let elbow = add(shoulder, dir(s.arm), l.upper_arm_m);
    let wrist = add(elbow, dir(s.arm), l.forearm_m);
    let finger = add(wrist, dir(s.hand), l.hand_m);
    [
        toe,
        ankle,
        knee,
        hip,
        pelvis_lower,
        pelvis_upper,
        shoulder,
        elbow,
        wrist,
        finger,
    ]
}

/// Landmark positions at one instant, global frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub points: [[f64; 2]; 10],
}

impl Pose {
    pub fn get(&self, l: Landmark) -> [f64; 2] {
        self.points[l.index()]
    }
}
