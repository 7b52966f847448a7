//! The body's vocabulary, shared by every stage: joints, landmarks and
//! segments with their angle conventions, poses, the segments the IMUs sit
//! on, the landmarks that carry a marker, and the point series of digitised
//! or tracked landmarks.
//!
//! Frames and conventions:
//! - Global: `x` along the pool in the swimming direction, `z` up, metres;
//!   `z = 0` is the water surface. The swimmer is prone, head first.
//! - Segment angles are built in an anatomical frame (X anterior, Y
//!   superior, counter-clockwise positive, viewed from the swimmer's right)
//!   and the prone body maps anatomical (X, Y) to global (x, z) = (Y, −X).
//! - Joint angles follow ISB signs: ankle dorsiflexion, knee flexion, hip
//!   flexion, pelvis–thorax (lumbar) flexion, shoulder flexion and wrist
//!   flexion are positive; pelvic pitch is positive for anterior tilt.
//!   Arms overhead are shoulder flexion ≈ 180°.

mod imu;
pub mod points;
mod skeleton;

pub use imu::ImuSegment;
pub use points::{KinematicsError, N_POINTS, PointSeries, Units};
pub use skeleton::{
    Joint, JointAngles, Landmark, Pose, Segment, SegmentAngles, SegmentLengths,
    joint_angles_from_segments, landmarks_anatomical, segment_angles,
};

/// The landmarks that carry a marker on the suit, in body order from the
/// toes (the elbow has none: it is derived from shoulder and wrist).
pub const MARKED: [Landmark; 9] = [
    Landmark::ToeTip,
    Landmark::Ankle,
    Landmark::Knee,
    Landmark::Hip,
    Landmark::PelvisLower,
    Landmark::PelvisUpper,
    Landmark::Shoulder,
    Landmark::Wrist,
    Landmark::Fingertip,
];
