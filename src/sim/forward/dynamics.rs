//! The equations of motion of the root under the joint targets, the
//! steering and the water's loads; their RK4 step; and the drag calibration.

use super::mechanics::Mechanics;
use super::{ForwardError, ForwardSettings, State, Steering, joint_targets};
use crate::sim::swimmer::{SwimmerParams, VirtualSwimmer};
use std::f64::consts::FRAC_PI_2;

/// What the equations of motion need besides the state.
#[derive(Debug, Clone)]
pub(super) struct Ctx<'a> {
    pub(super) mech: &'a Mechanics,
    pub(super) targets: &'a VirtualSwimmer,
    pub(super) cd: f64,
    pub(super) steering: bool,
    pub(super) steer: Steering,
    pub(super) reactive: bool,
    /// The mean orientation the steering holds at the trial's depth.
    pub(super) pitch_ref: f64,
}

impl Ctx<'_> {
    /// The orientation measure's error from the reference, and its rate.
    pub(super) fn orientation(&self, t_s: f64, y: &State) -> f64 {
        let a = self.targets.joint_angles_prescribed(t_s);
        self.mech.orientation(y[2], &self.mech.joint_q(&a))
    }

    /// The error of the low-passed orientation (two first-order stages)
    /// and the filtered rate.
    pub(super) fn orientation_error(&self, y: &State) -> (f64, f64) {
        let st = &self.steer;
        let (phi, rate) = (y[7], (y[6] - y[7]) / st.filter_s);
        if st.notch_q > 0.0 {
            // The depth's proportional term rides in the filtered signal
            // (see `notches`): the hip heaves with the kick too.
            let reference = self.pitch_ref
                + (st.k_depth_int_rad_m_s * y[8]).clamp(-st.depth_limit_rad, st.depth_limit_rad);
            return (phi - reference, rate);
        }
        let depth_err = -self.targets.params.depth_m - y[1];
        let reference = self.pitch_ref
            + (st.k_depth_rad_m * depth_err + st.k_depth_int_rad_m_s * y[8])
                .clamp(-st.depth_limit_rad, st.depth_limit_rad);
        (phi - reference, rate)
    }

    /// The steering moment on the pelvis: PID on the orientation error.
    pub(super) fn pitch_moment(&self, t_s: f64, y: &State) -> f64 {
        if !self.steering {
            return 0.0;
        }
        let st = &self.steer;
        let _ = t_s;
        let (e, rate) = self.orientation_error(y);
        -st.k_pitch * e - st.k_rate_s * rate - st.k_pitch_int_s * y[9]
    }

    pub(super) fn coordinates(&self, t_s: f64, y: &State) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (jq, jqd, jqdd) = joint_targets(self.mech, self.targets, t_s);
        let mut q = vec![y[0], y[1], y[2]];
        q.extend(&jq);
        let mut qd = vec![y[3], y[4], y[5]];
        qd.extend(&jqd);
        let mut qdd = vec![0.0; 3];
        qdd.extend(&jqdd);
        (q, qd, qdd)
    }

    /// The orientation measure through notches at the kick frequency and
    /// its second and third harmonics (states 10–15), so that the steering
    /// answers the body's drift and not the kick itself: a moment that
    /// follows the kick's own pitching does work on every kick.
    pub(super) fn notch_omegas(&self) -> [f64; 3] {
        let w = 2.0 * std::f64::consts::PI * self.targets.params.kick_frequency_hz;
        [w, 2.0 * w, 3.0 * w]
    }

    /// The notches' outputs in series, and the rates of their states (each
    /// ṅ₁ = n₂, ṅ₂ = −ω² n₁ − (ω/Q) n₂ + input; output input − (ω/Q) n₂).
    pub(super) fn notches(&self, t_s: f64, y: &State) -> (f64, [f64; 6]) {
        let q = self.steer.notch_q;
        let mut rates = [0.0; 6];
        if q <= 0.0 {
            return (self.orientation(t_s, y), rates);
        }
        // Orientation less the depth's proportional term (the reference it
        // sets), so both are notched.
        let st = &self.steer;
        let depth_err = -self.targets.params.depth_m - y[1];
        let x = self.orientation(t_s, y)
            - (st.k_depth_rad_m * depth_err).clamp(-st.depth_limit_rad, st.depth_limit_rad);
        let mut input = x;
        for (k, w) in self.notch_omegas().into_iter().enumerate() {
            let (n1, n2) = (y[10 + 2 * k], y[11 + 2 * k]);
            rates[2 * k] = n2;
            rates[2 * k + 1] = -w * w * n1 - w / q * n2 + input;
            input -= w / q * n2;
        }
        (input, rates)
    }

    pub(super) fn deriv(&self, t_s: f64, y: &State) -> State {
        let (notched, n) = self.notches(t_s, y);
        let (q, qd, qdd) = self.coordinates(t_s, y);
        let e = self.mech.eval(
            &q,
            &qd,
            &qdd,
            self.cd,
            self.reactive,
            self.pitch_moment(t_s, y),
            false,
        );
        let (depth_err, orientation_err) = if self.steering {
            (
                -self.targets.params.depth_m - y[1],
                self.orientation_error(y).0,
            )
        } else {
            (0.0, 0.0)
        };
        [
            y[3],
            y[4],
            y[5],
            e.root_acc[0],
            e.root_acc[1],
            e.root_acc[2],
            (notched - y[6]) / self.steer.filter_s,
            (y[6] - y[7]) / self.steer.filter_s,
            depth_err,
            orientation_err,
            n[0],
            n[1],
            n[2],
            n[3],
            n[4],
            n[5],
        ]
    }

    pub(super) fn rk4(&self, t: f64, y: &State, h: f64) -> State {
        let axpy = |a: &State, k: f64, b: &State| {
            let mut o = *a;
            for i in 0..o.len() {
                o[i] += k * b[i];
            }
            o
        };
        let k1 = self.deriv(t, y);
        let k2 = self.deriv(t + h / 2.0, &axpy(y, h / 2.0, &k1));
        let k3 = self.deriv(t + h / 2.0, &axpy(y, h / 2.0, &k2));
        let k4 = self.deriv(t + h, &axpy(y, h, &k3));
        let mut o = *y;
        for i in 0..o.len() {
            o[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        o
    }
}

pub(super) fn initial_state(
    mech: &Mechanics,
    targets: &VirtualSwimmer,
    params: &SwimmerParams,
    t_s: f64,
    reactive: bool,
) -> State {
    let (a, ad, _) = targets.target_rates(t_s);
    let mut q = vec![0.0, -params.depth_m, -FRAC_PI_2 - a.pelvic_pitch];
    q.extend(mech.joint_q(&a));
    let r = mech.momentum_consistent_root_rates(
        &q,
        &mech.joint_q(&ad),
        params.mean_velocity_m_s,
        reactive,
    );
    let phi = mech.orientation(q[2], &q[3..]);
    let w = 2.0 * std::f64::consts::PI * params.kick_frequency_hz;
    [
        q[0],
        q[1],
        q[2],
        r[0],
        r[1],
        r[2],
        phi,
        phi,
        0.0,
        0.0,
        phi / (w * w),
        0.0,
        phi / (4.0 * w * w),
        0.0,
        phi / (9.0 * w * w),
        0.0,
    ]
}

/// The mean orientation the steering holds: the measure's mean over one
/// kick of the targets with the root at the targets' mean pelvic pitch.
pub(super) fn pitch_reference(mech: &Mechanics, targets: &VirtualSwimmer) -> f64 {
    let p = 1.0 / targets.params.kick_frequency_hz;
    let n = 64;
    let c = &mech.pitch_weights;
    (0..n)
        .map(|i| {
            let j = targets.joint_angles(i as f64 / n as f64 * p);
            let q = mech.joint_q(&j);
            c[0] * (-FRAC_PI_2 - j.pelvic_pitch)
                + q.iter().zip(&c[1..]).map(|(q, w)| q * w).sum::<f64>()
        })
        .sum::<f64>()
        / n as f64
}

/// Mean hip speed over whole kicks after settling, for one drag coefficient.
fn mean_speed(params: &SwimmerParams, st: &ForwardSettings, cd: f64) -> Result<f64, ForwardError> {
    let mech = Mechanics::new(params)?;
    let targets = VirtualSwimmer::prescribed(params.clone());
    let h = st.step_s;
    let period = 1.0 / params.kick_frequency_hz;
    let settle = (st.settle_s / period).ceil() * period;
    let measure = 10.0 * period;
    let ctx = Ctx {
        mech: &mech,
        targets: &targets,
        cd,
        steering: st.steering,
        steer: st.steer,
        reactive: st.reactive,
        pitch_ref: pitch_reference(&mech, &targets),
    };
    let mut y = initial_state(&mech, &targets, params, 0.0, st.reactive);
    let n_settle = (settle / h).round() as usize;
    let n_total = ((settle + measure) / h).round() as usize;
    let mut x0 = 0.0;
    for k in 0..n_total {
        if k == n_settle {
            x0 = y[0];
        }
        y = ctx.rk4(k as f64 * h, &y, h);
        if !y.iter().all(|v| v.is_finite()) {
            return Err(ForwardError::Diverged { t_s: k as f64 * h });
        }
    }
    Ok((y[0] - x0) / (n_total - n_settle) as f64 / h)
}

/// Thesis eq. 5.1's equivalent drag coefficient: the `C_D` at which the
/// simulated swimmer's mean speed over whole kicks equals the trial's speed
/// within 0.003 m/s (the thesis's tolerance). Secant iteration on log C_D
/// against log speed. Returns (C_D, mean speed reached).
pub fn calibrate_drag(
    params: &SwimmerParams,
    st: &ForwardSettings,
) -> Result<(f64, f64), ForwardError> {
    let target = params.mean_velocity_m_s;
    // Kinematics do not depend on the seed's phase offset: calibrate one
    // canonical phase so every seed shares the coefficient.
    let mut p = params.clone();
    p.seed = 0;
    let mut cd = 0.2;
    let mut v = mean_speed(&p, st, cd)?;
    let mut slope = -0.5; // d ln V / d ln C_D for quadratic drag
    for _ in 0..8 {
        if (v - target).abs() < 0.003 {
            return Ok((cd, v));
        }
        let next = cd * ((target / v).ln() / slope).exp();
        let next = next.clamp(cd / 4.0, cd * 4.0);
        let vn = mean_speed(&p, st, next)?;
        let s = (vn / v).ln() / (next / cd).ln();
        if s.is_finite() && s < -0.05 {
            slope = s;
        }
        cd = next;
        v = vn;
    }
    if (v - target).abs() < 0.003 {
        Ok((cd, v))
    } else {
        Err(ForwardError::Calibration { cd, speed_m_s: v })
    }
}
