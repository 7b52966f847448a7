//! The body's motion: its checks, restriping onto other points, and
//! placing it in the pool at the swimming speed.

use super::{BodyMotion, LighthillError, SwimSpeed};
use crate::analysis::spline::CubicSpline;

pub(super) fn check_increasing(what: &'static str, v: &[f64]) -> Result<(), LighthillError> {
    if let Some(index) = v.iter().position(|x| !x.is_finite()) {
        return Err(LighthillError::NonFinite { what, index });
    }
    if let Some(i) = v.windows(2).position(|w| w[1] <= w[0]) {
        return Err(LighthillError::NotIncreasing { what, index: i + 1 });
    }
    Ok(())
}

impl BodyMotion {
    pub fn frames(&self) -> usize {
        self.t_s.len()
    }

    pub fn points(&self) -> usize {
        self.a_m.len()
    }

    /// Checks shapes, finiteness and ordering.
    pub fn validate(&self) -> Result<(), LighthillError> {
        let (nf, np) = (self.frames(), self.points());
        if np < 3 {
            return Err(LighthillError::TooFewPoints(np));
        }
        if nf < 4 {
            return Err(LighthillError::TooFewFrames(nf));
        }
        for (what, rows) in [("x_m frames", &self.x_m), ("z_m frames", &self.z_m)] {
            if rows.len() != nf {
                return Err(LighthillError::LengthMismatch {
                    what,
                    expected: nf,
                    found: rows.len(),
                });
            }
        }
        check_increasing("t_s", &self.t_s)?;
        check_increasing("a_m", &self.a_m)?;
        for (frame, (xr, zr)) in self.x_m.iter().zip(&self.z_m).enumerate() {
            for row in [xr, zr] {
                if row.len() != np {
                    return Err(LighthillError::FramePoints {
                        frame,
                        expected: np,
                        found: row.len(),
                    });
                }
            }
            if let Some(point) = xr
                .iter()
                .zip(zr)
                .position(|(x, z)| !x.is_finite() || !z.is_finite())
            {
                return Err(LighthillError::NonFinitePoint { frame, point });
            }
        }
        Ok(())
    }

    /// +1 if the head points to +x on average, −1 if to −x.
    pub fn swim_direction(&self) -> Result<f64, LighthillError> {
        self.validate()?;
        let last = self.points() - 1;
        let mean: f64 = self.x_m.iter().map(|r| r[last] - r[0]).sum::<f64>() / self.frames() as f64;
        let scale = self.a_m[last] - self.a_m[0];
        if mean.abs() > 1e-9 * scale {
            Ok(mean.signum())
        } else {
            Err(LighthillError::NoSwimDirection)
        }
    }

    /// Re-samples the points (and the depth profile) onto new parametric
    /// positions by linear interpolation along `a` in each frame, as the
    /// thesis does to give each segment its number of strips (§4.4). For a
    /// body of straight segments, keep the joints among `a_new_m` so the
    /// strips stay straight.
    pub fn restrip(
        &self,
        depth_m: &[f64],
        a_new_m: &[f64],
    ) -> Result<(BodyMotion, Vec<f64>), LighthillError> {
        self.validate()?;
        check_depth(depth_m, self.points())?;
        if a_new_m.len() < 3 {
            return Err(LighthillError::TooFewPoints(a_new_m.len()));
        }
        check_increasing("a_new_m", a_new_m)?;
        let (a0, a1) = (self.a_m[0], self.a_m[self.points() - 1]);
        if a_new_m[0] < a0 - 1e-12 || a_new_m[a_new_m.len() - 1] > a1 + 1e-12 {
            return Err(LighthillError::InvalidSetting {
                name: "a_new_m",
                reason: format!("must lie within the body, {a0}..{a1} m"),
            });
        }
        let lerp = |row: &[f64]| -> Vec<f64> {
            a_new_m
                .iter()
                .map(|&a| {
                    let j = self
                        .a_m
                        .partition_point(|&k| k <= a)
                        .saturating_sub(1)
                        .min(self.points() - 2);
                    let f = (a - self.a_m[j]) / (self.a_m[j + 1] - self.a_m[j]);
                    row[j] + f * (row[j + 1] - row[j])
                })
                .collect()
        };
        let motion = BodyMotion {
            t_s: self.t_s.clone(),
            a_m: a_new_m.to_vec(),
            x_m: self.x_m.iter().map(|r| lerp(r)).collect(),
            z_m: self.z_m.iter().map(|r| lerp(r)).collect(),
        };
        Ok((motion, lerp(depth_m)))
    }

    /// Thesis §4.4: the digitised swimmer is given in a frame fixed at the
    /// hands (the last point); subtract the finger-tip `x` in each frame and
    /// add the global displacement `∫ U dt` from the first frame, along the
    /// way the head points. `speed` must be `Constant` or `Measured`.
    pub fn placed_in_pool(&self, speed: &SwimSpeed) -> Result<BodyMotion, LighthillError> {
        self.placed_in_pool_at(speed, self.points() - 1)
    }

    /// As [`placed_in_pool`](Self::placed_in_pool), but the point that moves
    /// with `∫ U dt` is `reference` (an index along the body): the point the
    /// speed was measured at. A tow line belted at the waist measures the
    /// hip; the hands move relative to it as the body flexes (in a `t1`
    /// kick by ±2 cm at 2.3 Hz, about ±4 m/s² — a horizontal acceleration
    /// of the whole body that the hand-fixed frame invents, and which the
    /// inverse dynamics must then balance by a residual force at the root).
    pub fn placed_in_pool_at(
        &self,
        speed: &SwimSpeed,
        reference: usize,
    ) -> Result<BodyMotion, LighthillError> {
        if reference >= self.points() {
            return Err(LighthillError::InvalidSetting {
                name: "reference",
                reason: format!(
                    "point {reference} is not on the body ({} points)",
                    self.points()
                ),
            });
        }
        let dir = self.swim_direction()?;
        let (t0, t1) = (self.t_s[0], self.t_s[self.frames() - 1]);
        let displacement: Vec<f64> = match speed {
            SwimSpeed::BodyMean => {
                return Err(LighthillError::InvalidSetting {
                    name: "speed",
                    reason: "placing a hand-fixed body needs a given or measured speed".into(),
                });
            }
            SwimSpeed::Constant { speed_m_s } => {
                check_constant_speed(*speed_m_s)?;
                self.t_s.iter().map(|t| speed_m_s * (t - t0)).collect()
            }
            SwimSpeed::Measured { t_s, speed_m_s } => {
                let spline = measured_speed_spline(t_s, speed_m_s, t0, t1)?;
                let base = spline.integral_to(t0);
                self.t_s
                    .iter()
                    .map(|&t| spline.integral_to(t) - base)
                    .collect()
            }
        };
        let x_m = self
            .x_m
            .iter()
            .zip(&displacement)
            .map(|(row, d)| row.iter().map(|x| x - row[reference] + dir * d).collect())
            .collect();
        Ok(BodyMotion {
            t_s: self.t_s.clone(),
            a_m: self.a_m.clone(),
            x_m,
            z_m: self.z_m.clone(),
        })
    }
}

pub(super) fn check_depth(depth_m: &[f64], np: usize) -> Result<(), LighthillError> {
    if depth_m.len() != np {
        return Err(LighthillError::LengthMismatch {
            what: "depth_m",
            expected: np,
            found: depth_m.len(),
        });
    }
    if let Some(point) = depth_m.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
        return Err(LighthillError::InvalidDepth { point });
    }
    Ok(())
}

pub(super) fn check_constant_speed(speed_m_s: f64) -> Result<(), LighthillError> {
    if speed_m_s.is_finite() {
        Ok(())
    } else {
        Err(LighthillError::InvalidSetting {
            name: "speed",
            reason: "constant speed must be finite".into(),
        })
    }
}

pub(super) fn measured_speed_spline(
    t_s: &[f64],
    speed_m_s: &[f64],
    need_start_s: f64,
    need_end_s: f64,
) -> Result<CubicSpline, LighthillError> {
    if t_s.len() != speed_m_s.len() {
        return Err(LighthillError::LengthMismatch {
            what: "measured speed_m_s",
            expected: t_s.len(),
            found: speed_m_s.len(),
        });
    }
    if t_s.len() < 2 {
        return Err(LighthillError::InvalidSetting {
            name: "speed",
            reason: "a measured speed needs at least 2 samples".into(),
        });
    }
    check_increasing("measured t_s", t_s)?;
    if let Some(index) = speed_m_s.iter().position(|v| !v.is_finite()) {
        return Err(LighthillError::NonFinite {
            what: "measured speed_m_s",
            index,
        });
    }
    // Allow a microsecond of clock rounding at either end.
    let (start_s, end_s) = (t_s[0], t_s[t_s.len() - 1]);
    if start_s > need_start_s + 1e-6 || end_s < need_end_s - 1e-6 {
        return Err(LighthillError::SpeedSeriesTooShort {
            start_s,
            end_s,
            need_start_s,
            need_end_s,
        });
    }
    Ok(CubicSpline::natural(t_s, speed_m_s)?)
}
