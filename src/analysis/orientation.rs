//! Orientation from a 9-axis IMU: a quaternion type, a sensor-fusion filter
//! (gyro, accelerometer, magnetometer) and the mounting calibration that
//! turns each sensor's orientation into its segment's.
//!
//! Frames: the filter's Earth frame is NWU (`x` magnetic north, `y` west,
//! `z` up). The pool frame is the swimmer's global frame of
//! [`crate::body`] (`x` along the pool in the swimming direction,
//! `z` up), a heading turn of the Earth frame. A segment's body frame has
//! `x` along the segment (the same direction as its
//! [`crate::body::SegmentAngles`] angle: proximal to distal away from
//! the hip), `y` to the athlete's left, `z = x × y`; in the pool its
//! rotation is a turn about `y` by minus the segment's global inclination.
//!
//! Why our own filter rather than a crate (see `docs/imu.md`): `imu-fusion`
//! 0.2 (a port of x-io Fusion) is `f32` and its crate states no licence;
//! `ahrs` 0.8 brings nalgebra and simba, and its Madgwick and Mahony have no
//! acceleration rejection and no use of the magnetometer as a full vector
//! reference. During a dolphin kick the shank's linear acceleration reaches
//! several g, so the accelerometer must be rejected most of the time and the
//! magnetometer (untouched by acceleration) has to hold the inclination.
//! The filter below is a Mahony complementary filter (Mahony et al. 2008,
//! IEEE TAC 53:1203) with two vector references, x-io-Fusion-style
//! rejection of disturbed references, a start-up gain ramp and an integral
//! gyro-bias estimate; about 200 lines of `f64`.

use nalgebra::{Matrix3, Quaternion, Rotation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

pub const STANDARD_GRAVITY: f64 = 9.81;

pub type Vec3 = [f64; 3];

pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

pub fn scale(a: Vec3, k: f64) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a / |a|`, or `None` for a zero or non-finite vector.
pub fn normalized(a: Vec3) -> Option<Vec3> {
    let n = norm(a);
    (n.is_finite() && n > 1e-12).then(|| scale(a, 1.0 / n))
}

/// Angle between two vectors, radians (0 for a zero vector).
pub fn angle_between(a: Vec3, b: Vec3) -> f64 {
    let c = cross(a, b);
    norm(c).atan2(dot(a, b))
}

/// A 3×3 rotation matrix, rows first.
pub type Mat3 = [[f64; 3]; 3];

/// As nalgebra's matrix.
pub fn to_matrix3(m: &Mat3) -> Matrix3<f64> {
    Matrix3::new(
        m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
    )
}

/// From nalgebra's matrix.
pub fn from_matrix3(m: &Matrix3<f64>) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

pub fn mat_vec(m: &Mat3, v: Vec3) -> Vec3 {
    (to_matrix3(m) * Vector3::from(v)).into()
}

pub fn mat_t_vec(m: &Mat3, v: Vec3) -> Vec3 {
    to_matrix3(m).tr_mul(&Vector3::from(v)).into()
}

pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    from_matrix3(&(to_matrix3(a) * to_matrix3(b)))
}

pub fn transpose(m: &Mat3) -> Mat3 {
    from_matrix3(&to_matrix3(m).transpose())
}

/// A matrix whose columns are `a`, `b`, `c`.
pub fn from_columns(a: Vec3, b: Vec3, c: Vec3) -> Mat3 {
    from_matrix3(&Matrix3::from_columns(&[a.into(), b.into(), c.into()]))
}

/// A unit quaternion `w + xi + yj + zk`. As a rotation from frame A to
/// frame B it maps A-coordinates to B-coordinates: `v_B = q v_A q*`. The
/// arithmetic is nalgebra's [`UnitQuaternion`]; this type is the plain
/// `{w, x, y, z}` written to the run folder's files.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quat {
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Default for Quat {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Quat {
    pub const IDENTITY: Quat = Quat {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    pub fn new(w: f64, x: f64, y: f64, z: f64) -> Self {
        Self { w, x, y, z }
    }

    /// As nalgebra's unit quaternion (taken as unit, not renormalised).
    pub fn to_nalgebra(self) -> UnitQuaternion<f64> {
        UnitQuaternion::new_unchecked(Quaternion::new(self.w, self.x, self.y, self.z))
    }

    pub fn from_nalgebra(q: &Quaternion<f64>) -> Self {
        Self::new(q.w, q.i, q.j, q.k)
    }

    /// Rotation by `angle` (rad) about `axis` (any length; zero gives identity).
    pub fn from_axis_angle(axis: Vec3, angle: f64) -> Self {
        let Some(u) = normalized(axis) else {
            return Self::IDENTITY;
        };
        let q = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(Vector3::from(u)), angle);
        Self::from_nalgebra(q.quaternion())
    }

    /// The rotation `exp(v / 2)`: turning by `|v|` about `v`.
    pub fn from_rotation_vector(v: Vec3) -> Self {
        let a = norm(v);
        if a < 1e-12 {
            return Self::new(1.0, v[0] / 2.0, v[1] / 2.0, v[2] / 2.0).normalize();
        }
        Self::from_axis_angle(v, a)
    }

    pub fn norm(&self) -> f64 {
        (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }

    pub fn normalize(self) -> Self {
        let n = self.norm();
        if !(n.is_finite() && n > 0.0) {
            return Self::IDENTITY;
        }
        Self::new(self.w / n, self.x / n, self.y / n, self.z / n)
    }

    pub fn conj(self) -> Self {
        Self::new(self.w, -self.x, -self.y, -self.z)
    }

    /// Hamilton product `self ⊗ o` (apply `o` first, then `self`).
    pub fn compose(self, o: Quat) -> Quat {
        Self::from_nalgebra(&(self.to_nalgebra().into_inner() * o.to_nalgebra().into_inner()))
    }

    pub fn rotate(&self, v: Vec3) -> Vec3 {
        self.to_nalgebra()
            .transform_vector(&Vector3::from(v))
            .into()
    }

    /// The inverse rotation of `v`.
    pub fn rotate_inverse(&self, v: Vec3) -> Vec3 {
        self.to_nalgebra()
            .inverse_transform_vector(&Vector3::from(v))
            .into()
    }

    pub fn to_matrix(&self) -> Mat3 {
        from_matrix3(self.to_nalgebra().to_rotation_matrix().matrix())
    }

    /// From a rotation matrix (nalgebra's, Shepperd's method: stable for
    /// every angle).
    pub fn from_matrix(m: &Mat3) -> Quat {
        let r = Rotation3::from_matrix_unchecked(to_matrix3(m));
        Self::from_nalgebra(UnitQuaternion::from_rotation_matrix(&r).quaternion()).normalize()
    }

    /// The rotation angle between two orientations, radians, in [0, π]. By
    /// atan2 rather than nalgebra's `angle_to`, whose acos resolves no
    /// angle under ~3e-8 rad (the round-trip test asks 1e-9).
    pub fn angle_to(&self, o: &Quat) -> f64 {
        let d = self.conj().compose(*o);
        let v = (d.x * d.x + d.y * d.y + d.z * d.z).sqrt();
        2.0 * v.atan2(d.w.abs())
    }

    /// Normalised linear interpolation (a stand-in for slerp at small angles),
    /// taking the shorter way.
    pub fn nlerp(self, o: Quat, t: f64) -> Quat {
        let d = self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z;
        let s = if d < 0.0 { -1.0 } else { 1.0 };
        Quat::new(
            self.w * (1.0 - t) + s * o.w * t,
            self.x * (1.0 - t) + s * o.x * t,
            self.y * (1.0 - t) + s * o.y * t,
            self.z * (1.0 - t) + s * o.z * t,
        )
        .normalize()
    }
}

/// Rotation about the pool's lateral axis for a segment whose global
/// inclination (in the x–z plane, counter-clockwise from +x) is `g`: it
/// takes the body `x` axis to `(cos g, 0, sin g)`.
pub fn sagittal_rotation(g: f64) -> Mat3 {
    from_matrix3(Rotation3::from_axis_angle(&Vector3::y_axis(), -g).matrix())
}

/// Rotation about `z` (a heading turn) by `psi`.
pub fn heading_rotation(psi: f64) -> Mat3 {
    from_matrix3(Rotation3::from_axis_angle(&Vector3::z_axis(), psi).matrix())
}

/// Sensor-to-Earth rotation from one gravity and one field measurement
/// (both in sensor coordinates): TRIAD with gravity primary.
pub fn orientation_from_vectors(accel: Vec3, mag: Vec3) -> Option<Quat> {
    let up = normalized(accel)?;
    let west = normalized(cross(up, mag))?;
    let north = cross(west, up);
    // Rows of the sensor→Earth matrix are the Earth axes in sensor coordinates.
    Some(Quat::from_matrix(&[north, west, up]))
}

/// Gains and thresholds of [`OrientationFilter`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FilterSettings {
    /// Proportional gain on the gravity error, rad/s per unit error.
    pub accel_gain: f64,
    /// Proportional gain on the field-direction error.
    pub mag_gain: f64,
    /// Proportional gain on the heading error (tilt-compensated field), rad/s per rad.
    pub heading_gain: f64,
    /// Integral gain: how fast the gyro-bias estimate follows, 1/s.
    pub bias_gain: f64,
    /// Largest accepted bias estimate, rad/s.
    pub bias_limit: f64,
    /// Gravity reference rejected when the measurement is further than this
    /// from the predicted direction, degrees (x-io Fusion's default 10°).
    pub accel_rejection_deg: f64,
    /// ... or when its magnitude is off g by more than this fraction.
    pub accel_magnitude_tolerance: f64,
    /// Field reference rejected when its magnitude is off the reference by
    /// more than this fraction.
    pub mag_magnitude_tolerance: f64,
    /// ... or its direction is off the prediction by more than this.
    pub mag_rejection_deg: f64,
    /// Gains start this many times higher and ramp down (Fusion: 10).
    pub startup_boost: f64,
    pub startup_s: f64,
    /// Accept a disturbed gravity reference again after this long without
    /// any reference (Fusion's recovery trigger).
    pub rejection_timeout_s: f64,
}

impl Default for FilterSettings {
    fn default() -> Self {
        Self {
            accel_gain: 0.5,
            mag_gain: 0.5,
            heading_gain: 0.5,
            bias_gain: 0.05,
            bias_limit: 0.2,
            accel_rejection_deg: 10.0,
            accel_magnitude_tolerance: 0.1,
            mag_magnitude_tolerance: 0.1,
            mag_rejection_deg: 20.0,
            startup_boost: 10.0,
            startup_s: 3.0,
            rejection_timeout_s: 5.0,
        }
    }
}

/// What the filter did with the last sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FilterFlags {
    pub initialising: bool,
    pub accel_rejected: bool,
    pub mag_rejected: bool,
}

/// Counters over a whole stream.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FilterStats {
    pub samples: u64,
    pub accel_rejected: u64,
    pub mag_rejected: u64,
    pub recoveries: u64,
}

/// Mahony-type complementary filter with gravity and magnetic-field
/// references. Feed calibrated samples in order; it gives the sensor's
/// orientation in the Earth frame (NWU).
#[derive(Debug, Clone)]
pub struct OrientationFilter {
    pub settings: FilterSettings,
    q: Quat,
    bias: Vec3,
    /// The field's direction in the Earth frame (north and down components).
    field_ref: Vec3,
    field_magnitude: f64,
    elapsed_s: f64,
    since_reference_s: f64,
    initialised: bool,
    pub stats: FilterStats,
}

impl OrientationFilter {
    pub fn new(settings: FilterSettings) -> Self {
        Self {
            settings,
            q: Quat::IDENTITY,
            bias: [0.0; 3],
            field_ref: [1.0, 0.0, 0.0],
            field_magnitude: 0.0,
            elapsed_s: 0.0,
            since_reference_s: 0.0,
            initialised: false,
            stats: FilterStats::default(),
        }
    }

    /// A known gyro bias (e.g. the mean rate while standing still), rad/s.
    pub fn with_bias(mut self, bias: Vec3) -> Self {
        self.bias = bias;
        self
    }

    pub fn quaternion(&self) -> Quat {
        self.q
    }

    pub fn bias(&self) -> Vec3 {
        self.bias
    }

    fn boost(&self) -> f64 {
        let s = &self.settings;
        if self.elapsed_s >= s.startup_s || s.startup_s <= 0.0 {
            1.0
        } else {
            let f = self.elapsed_s / s.startup_s;
            s.startup_boost + (1.0 - s.startup_boost) * f
        }
    }

    /// One sample: gyro rad/s, accel m/s² (specific force), mag in any unit
    /// (`None` without a magnetometer), `dt` seconds since the last sample.
    pub fn update(&mut self, gyro: Vec3, accel: Vec3, mag: Option<Vec3>, dt: f64) -> FilterFlags {
        let s = self.settings;
        let dt = if dt.is_finite() {
            dt.clamp(0.0, 0.1)
        } else {
            0.0
        };
        self.stats.samples += 1;
        let mag = mag.filter(|m| m.iter().all(|v| v.is_finite()) && norm(*m) > 0.0);
        if !self.initialised {
            let q = match mag {
                Some(m) => orientation_from_vectors(accel, m),
                None => normalized(accel).map(|up| {
                    // Tilt only: the shortest turn from `up` to z.
                    let axis = cross(up, [0.0, 0.0, 1.0]);
                    Quat::from_axis_angle(axis, angle_between(up, [0.0, 0.0, 1.0]))
                }),
            };
            if let Some(q) = q {
                self.q = q;
                if let Some(m) = mag {
                    self.learn_field(accel, m, 1.0);
                }
                self.initialised = true;
            }
            return FilterFlags {
                initialising: true,
                ..Default::default()
            };
        }
        self.elapsed_s += dt;
        let boost = self.boost();
        let initialising = boost > 1.0;
        let mut flags = FilterFlags {
            initialising,
            ..Default::default()
        };
        let mut error = [0.0; 3];

        // Gravity: measured up vs predicted up, in sensor coordinates.
        let up_pred = self.q.rotate_inverse([0.0, 0.0, 1.0]);
        let a_norm = norm(accel);
        let mut use_accel = false;
        if let Some(up) = normalized(accel) {
            let off = angle_between(up, up_pred).to_degrees();
            let mag_ok = (a_norm / STANDARD_GRAVITY - 1.0).abs() <= s.accel_magnitude_tolerance;
            use_accel = initialising
                || (off <= s.accel_rejection_deg && mag_ok)
                || self.since_reference_s > s.rejection_timeout_s;
            if use_accel {
                if self.since_reference_s > s.rejection_timeout_s {
                    self.stats.recoveries += 1;
                }
                error = add(error, scale(cross(up, up_pred), s.accel_gain * boost));
            }
        }
        if !use_accel {
            flags.accel_rejected = true;
            self.stats.accel_rejected += 1;
        }

        // Field: measured direction vs predicted, in sensor coordinates.
        let mut use_mag = false;
        if let Some(m) = mag {
            if initialising {
                self.learn_field(accel, m, dt / s.startup_s.max(dt));
            }
            let m_norm = norm(m);
            let m_pred = self.q.rotate_inverse(self.field_ref);
            if let Some(mu) = normalized(m) {
                let off = angle_between(mu, m_pred).to_degrees();
                let size_ok = self.field_magnitude > 0.0
                    && (m_norm / self.field_magnitude - 1.0).abs() <= s.mag_magnitude_tolerance;
                use_mag = initialising || (size_ok && off <= s.mag_rejection_deg);
                if use_mag {
                    error = add(error, scale(cross(mu, m_pred), s.mag_gain * boost));
                    // Heading on its own gain: with a steep dip (66° in the
                    // UK) the full-vector term alone corrects heading only
                    // with cos²(dip) of its gain.
                    let me = self.q.rotate(m);
                    let heading_error = me[1].atan2(me[0]);
                    error = add(
                        error,
                        scale(up_pred, -s.heading_gain * boost * heading_error),
                    );
                }
            }
            if !use_mag {
                flags.mag_rejected = true;
                self.stats.mag_rejected += 1;
            }
        }
        if use_accel || use_mag {
            self.since_reference_s = 0.0;
        } else {
            self.since_reference_s += dt;
        }

        // Integral action on the bias, only once the start-up is over.
        if !initialising && (use_accel || use_mag) {
            for (b, e) in self.bias.iter_mut().zip(error) {
                *b = (*b - s.bias_gain * e * dt).clamp(-s.bias_limit, s.bias_limit);
            }
        }
        let omega = add(sub(gyro, self.bias), error);
        self.q = self
            .q
            .compose(Quat::from_rotation_vector(scale(omega, dt)))
            .normalize();
        flags
    }

    /// Running estimate of the field's dip and size during the start-up,
    /// from the angle between the measured field and gravity (so it does
    /// not depend on the orientation estimate, which is still settling);
    /// north is along +x by definition. Only samples near 1 g count.
    fn learn_field(&mut self, accel: Vec3, m: Vec3, weight: f64) {
        let (Some(up), Some(mu)) = (normalized(accel), normalized(m)) else {
            return;
        };
        if (norm(accel) / STANDARD_GRAVITY - 1.0).abs() > 0.05 {
            return;
        }
        let v = dot(mu, up).clamp(-1.0, 1.0);
        let cur = [(1.0 - v * v).sqrt(), 0.0, v];
        let w = if self.field_magnitude > 0.0 {
            weight.clamp(0.0, 1.0)
        } else {
            1.0
        };
        self.field_ref = normalized(add(scale(self.field_ref, 1.0 - w), scale(cur, w)))
            .unwrap_or(self.field_ref);
        self.field_magnitude = self.field_magnitude * (1.0 - w) + norm(m) * w;
    }
}

/// Up vectors of a segment's body frame in the two calibration postures.
/// Standing in the anatomical position every joint angle is zero and the
/// segment's global direction is its anatomical one; lying prone, head in
/// the direction of travel, it is turned by −90° (the prone mapping).
pub fn calibration_up_vectors(anatomical_angle_at_zero: f64) -> (Vec3, Vec3) {
    let up = [0.0, 0.0, 1.0];
    let stand = mat_t_vec(&sagittal_rotation(anatomical_angle_at_zero), up);
    let lie = mat_t_vec(&sagittal_rotation(anatomical_angle_at_zero - PI / 2.0), up);
    (stand, lie)
}

/// The result of the two-posture mounting calibration for one sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mounting {
    /// Segment body frame expressed in the sensor frame (`v_S = q v_B q*`).
    pub sensor_from_body: Quat,
    /// Angle between the two measured gravity directions, degrees (90 for a
    /// perfect stand-then-lie; far from it means the postures were not held).
    pub posture_angle_deg: f64,
}

/// TRIAD: the rotation that takes the body-frame up vectors of the two
/// postures onto the measured sensor-frame ones (standing primary).
pub fn mounting_from_postures(
    stand_up_sensor: Vec3,
    lie_up_sensor: Vec3,
    stand_up_body: Vec3,
    lie_up_body: Vec3,
) -> Option<Mounting> {
    let triad = |a: Vec3, b: Vec3| -> Option<Mat3> {
        let t1 = normalized(a)?;
        let t2 = normalized(cross(t1, b))?;
        let t3 = cross(t1, t2);
        Some(from_columns(t1, t2, t3))
    };
    let s = triad(stand_up_sensor, lie_up_sensor)?;
    let b = triad(stand_up_body, lie_up_body)?;
    // R_SB b_i = s_i for the triad columns: R_SB = S Bᵀ.
    let r = mat_mul(&s, &transpose(&b));
    Some(Mounting {
        sensor_from_body: Quat::from_matrix(&r),
        posture_angle_deg: angle_between(stand_up_sensor, lie_up_sensor).to_degrees(),
    })
}

/// Inclination of a segment in the pool's x–z plane (CCW from +x) from its
/// body-to-pool rotation: the direction of its long axis.
pub fn sagittal_inclination(body_to_pool: &Quat) -> f64 {
    let v = body_to_pool.rotate([1.0, 0.0, 0.0]);
    v[2].atan2(v[0])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3, tol: f64) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn quaternion_matrix_round_trip() {
        let q = Quat::from_axis_angle([0.3, -1.0, 0.5], 2.2);
        let m = q.to_matrix();
        let back = Quat::from_matrix(&m);
        assert!(q.angle_to(&back) < 1e-9);
        let v = [0.2, 0.7, -1.1];
        assert!(close(
            q.rotate(v),
            q.compose(Quat::new(0.0, v[0], v[1], v[2]))
                .compose(q.conj())
                .xyz(),
            1e-12
        ));
        assert!(close(q.rotate_inverse(q.rotate(v)), v, 1e-12));
        // Composition order: (a ⊗ b) v = a (b v).
        let a = Quat::from_axis_angle([1.0, 0.0, 0.0], 0.4);
        let b = Quat::from_axis_angle([0.0, 0.0, 1.0], 1.1);
        assert!(close(a.compose(b).rotate(v), a.rotate(b.rotate(v)), 1e-12));
    }

    impl Quat {
        fn xyz(&self) -> Vec3 {
            [self.x, self.y, self.z]
        }
    }

    #[test]
    fn sagittal_rotation_points_the_long_axis() {
        for g in [-2.0, -0.5, 0.0, 1.0, 3.0] {
            let q = Quat::from_matrix(&sagittal_rotation(g));
            let d = sagittal_inclination(&q) - g;
            assert!((d + PI).rem_euclid(2.0 * PI) - PI < 1e-9);
        }
    }

    #[test]
    fn triad_recovers_a_mounting() {
        let truth = Quat::from_axis_angle([0.2, 0.9, -0.4], 1.3);
        for alpha in [-PI / 2.0, PI / 2.0] {
            let (sb, lb) = calibration_up_vectors(alpha);
            assert!((angle_between(sb, lb) - PI / 2.0).abs() < 1e-12);
            let m = mounting_from_postures(truth.rotate(sb), truth.rotate(lb), sb, lb).unwrap();
            assert!(m.sensor_from_body.angle_to(&truth) < 1e-9);
            assert!((m.posture_angle_deg - 90.0).abs() < 1e-9);
        }
    }

    #[test]
    fn filter_converges_from_vectors_and_tracks_a_turn() {
        let field = [0.196, 0.0, -0.445];
        let truth0 = Quat::from_axis_angle([1.0, 2.0, 0.5], 0.8);
        let mut f = OrientationFilter::new(FilterSettings::default());
        let dt = 1.0 / 512.0;
        let rate = [0.0, 0.0, 0.3];
        let mut truth = truth0;
        for _ in 0..(512 * 20) {
            let a = truth.rotate_inverse([0.0, 0.0, STANDARD_GRAVITY]);
            let m = truth.rotate_inverse(field);
            f.update(rate, a, Some(m), dt);
            truth = truth.compose(Quat::from_rotation_vector(scale(rate, dt)));
        }
        assert!(f.quaternion().angle_to(&truth).to_degrees() < 0.2);
    }
}
