//! The body segments the Shimmer IMUs are strapped to.

use super::{JointAngles, Segment, segment_angles};
use serde::{Deserialize, Serialize};

/// Where the four IMUs of thesis section 8.1.2 sit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImuSegment {
    Shank,
    Thigh,
    Pelvis,
    Sternum,
}

impl ImuSegment {
    pub const ALL: [ImuSegment; 4] = [
        ImuSegment::Shank,
        ImuSegment::Thigh,
        ImuSegment::Pelvis,
        ImuSegment::Sternum,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ImuSegment::Shank => "shank",
            ImuSegment::Thigh => "thigh",
            ImuSegment::Pelvis => "pelvis",
            ImuSegment::Sternum => "sternum",
        }
    }

    /// The swimmer segment whose orientation this sensor follows (the
    /// sternum sits on the trunk).
    pub fn body_segment(self) -> Segment {
        match self {
            ImuSegment::Shank => Segment::Shank,
            ImuSegment::Thigh => Segment::Thigh,
            ImuSegment::Pelvis => Segment::Pelvis,
            ImuSegment::Sternum => Segment::Trunk,
        }
    }

    /// The segment's anatomical angle when every joint angle is zero
    /// (standing): legs point down, pelvis and trunk up.
    pub fn anatomical_angle_at_zero(self) -> f64 {
        segment_angles(&JointAngles::default()).get(self.body_segment())
    }

    /// A stable number per sensor (seeds, ordering).
    pub fn index(self) -> u64 {
        self as u64
    }
}

impl std::str::FromStr for ImuSegment {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "shank" => Ok(ImuSegment::Shank),
            "thigh" => Ok(ImuSegment::Thigh),
            "pelvis" => Ok(ImuSegment::Pelvis),
            "sternum" | "trunk" | "thorax" => Ok(ImuSegment::Sternum),
            other => Err(format!(
                "unknown segment '{other}' (expected shank, thigh, pelvis or sternum)"
            )),
        }
    }
}

impl std::fmt::Display for ImuSegment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
