//! Physics checks of the whole solve chain on the virtual swimmer's true
//! points (issue 12 points 1–2, issue 11 point 6): the applied hydrodynamic
//! loads add up to Lighthill's force, the body's work–energy balance closes,
//! and the effect of the angle filter on the mean thrust.

use poolside::bench::synthetic_solve_input_for;
use poolside::model::chain::{Smoothing, solve_chain};
use poolside::sim::swimmer::Technique;

/// The work–energy balance of the inverse dynamics over whole kicks closes
/// to 0.1 % of its largest term (the equations of motion make it zero; what
/// is left is the trapezoid on the 250 Hz grid against energies taken at
/// the ends). The applied reactive loads sum to (T, Q) at every Lighthill
/// sample; the muscles' net work equals the actuated joints' work where the
/// recruitment balanced every sample.
#[test]
fn energy_closes_on_t1_and_t2() {
    for tech in [Technique::T1, Technique::T2] {
        let input = synthetic_solve_input_for(10, tech);
        let out = solve_chain(&input).unwrap();
        let m = out.muscles.as_ref().expect("muscles ran");
        let e = &m.energy;
        let lh = &out.lighthill;
        println!(
            "{tech}: joints {:.1} J (actuated {:.1}, held {:.1}), muscles net {:.1} J, residual F {:.1} J, M {:.1} J, loads {:.1} J (reactive {:.1}, drag {:.1}), ΔKE {:.2} J, ΔPE {:.2} J, closure {:.3} J = {:.2e} of {:.1} J",
            e.actuated_joint_work_j + e.held_joint_work_j,
            e.actuated_joint_work_j,
            e.held_joint_work_j,
            e.muscle_net_work_j,
            e.residual_force_work_j,
            e.residual_moment_work_j,
            e.load_work_j,
            e.reactive_load_work_j.unwrap(),
            e.drag_load_work_j.unwrap(),
            e.kinetic_energy_change_j,
            e.potential_energy_change_j,
            e.closure_j,
            e.closure_relative,
            e.largest_term_j,
        );
        println!(
            "  per joint {:?}; W_O + wake {:.1} J, joints / water {:.3}; residual RMS {:.1} N = {:.3} BW, {:.1} N·m = {:.4} BW·h; load sum error {:.2e} N",
            e.joint_work_j
                .iter()
                .map(|(k, v)| format!("{k} {v:.1}"))
                .collect::<Vec<_>>(),
            e.water_work_j.unwrap(),
            e.joint_work_over_water_work.unwrap(),
            e.residual_force_rms_n,
            e.residual_force_rms_over_weight,
            e.residual_moment_rms_nm,
            e.residual_moment_rms_over_weight_height.unwrap(),
            e.load_sum_error_n.unwrap(),
        );
        println!(
            "  W_M {:.0} J, eta_P {:?}, mean largest activity {:.3}, infeasible {}, peak |hip moment| {:.0} N·m",
            m.muscle_work_j,
            out.propulsive_efficiency,
            m.mean_max_activity,
            m.infeasible.len(),
            m.joint_moment_nm[m.joint_names.iter().position(|n| n == "hip_r").unwrap()]
                .iter()
                .fold(0.0_f64, |a, v| a.max(v.abs())),
        );
        println!("  muscle step timings {:?}", m.timings_s);
        assert!(e.closure_relative <= 1e-3, "{tech}: {}", e.closure_relative);
        assert!(e.largest_term_j > 0.0);
        // Rounding only: the loads are the strip forces themselves.
        assert!(e.load_sum_error_n.unwrap() < 1e-9 * lh.peak_thrust_n.abs().max(1.0));
        // The balance spans the whole kicks the Lighthill step solved.
        assert!((e.span_s[0] - lh.t_s[0]).abs() < 1e-9);
        assert!((e.span_s[1] - lh.t_s[lh.t_s.len() - 1]).abs() < 1e-9);
        if m.infeasible.is_empty() {
            let w = e.actuated_joint_work_j;
            assert!(
                (e.muscle_net_work_j - w).abs() <= 1e-3 * w.abs().max(1.0),
                "{tech}: muscles {} vs joints {w}",
                e.muscle_net_work_j
            );
        }
        // The drag is against the swimming direction and does negative work.
        assert!(e.drag_load_work_j.unwrap() < 0.0);
    }
}

/// Issue 11, point 6: how much the angle filter moves the mean thrust on
/// the swimmer's large-amplitude kicks (toe amplitude ≈ 0.3 m). The truth's
/// joint angles are harmonics of the kick frequency, so the Fourier fit
/// (`--filter fourier:N`) with enough harmonics returns them; the 6 Hz
/// Butterworth (the thesis's default) cuts the higher harmonics and its
/// zero-lag pass still bends the record's ends. Printed for the docs; the
/// asserts pin only what the filters must do: Fourier within 1 % of no
/// filter, and every figure finite.
#[test]
fn angle_filter_effect_on_mean_thrust() {
    for tech in [Technique::T1, Technique::T2] {
        let mean = |smoothing: Smoothing| {
            let mut input = synthetic_solve_input_for(10, tech);
            input.settings.muscles = false;
            input.settings.smoothing = smoothing;
            let out = solve_chain(&input).unwrap();
            (out.lighthill.mean_thrust_n, out.kick_amplitude_m.unwrap())
        };
        let (none, amp) = mean(Smoothing::None);
        let (bw, _) = mean(Smoothing::Butterworth { cutoff_hz: 6.0 });
        let (f5, _) = mean(Smoothing::Fourier { harmonics: 5 });
        let (f8, _) = mean(Smoothing::Fourier { harmonics: 8 });
        println!(
            "{tech}: kick amplitude {amp:.3} m; mean thrust unfiltered {none:.2} N, Butterworth 6 Hz {bw:.2} N ({:+.2} %), Fourier 5 {f5:.2} N ({:+.2} %), Fourier 8 {f8:.2} N ({:+.2} %)",
            (bw / none - 1.0) * 100.0,
            (f5 / none - 1.0) * 100.0,
            (f8 / none - 1.0) * 100.0,
        );
        assert!(none.is_finite() && bw.is_finite() && f5.is_finite());
        assert!((f8 / none - 1.0).abs() < 0.01, "{tech}: {f8} vs {none}");
    }
}
