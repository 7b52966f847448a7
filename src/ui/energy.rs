//! The energy balance of the inverse dynamics and what the residual
//! reduction changed, as the feedback screen's details show them: every
//! term over the solved kicks, side by side, so that a coach's "why" and a
//! researcher's check are one click from the figures.

use crate::run::results::Results;
use eframe::egui;

/// Label and text of each line, in the order shown (empty without a muscle
/// step).
pub fn lines(r: &Results) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let j = |x: f64| format!("{x:.1} J");
    if let Some(e) = &r.energy {
        out.push((
            "span".into(),
            format!("{:.2}–{:.2} s", e.span_s[0], e.span_s[1]),
        ));
        out.push(("joint moments, actuated".into(), j(e.actuated_joint_work_j)));
        out.push(("joint moments, arms held".into(), j(e.held_joint_work_j)));
        out.push(("muscles' net work W+ − W−".into(), j(e.muscle_net_work_j)));
        out.push(("root residual force".into(), j(e.residual_force_work_j)));
        out.push(("root residual moment".into(), j(e.residual_moment_work_j)));
        out.push(("applied loads".into(), j(e.load_work_j)));
        if let (Some(a), Some(b)) = (e.reactive_load_work_j, e.drag_load_work_j) {
            out.push((
                "  of which reactive / drag".into(),
                format!("{a:.1} / {b:.1} J"),
            ));
        }
        out.push(("Δ kinetic energy".into(), j(e.kinetic_energy_change_j)));
        out.push(("Δ potential energy".into(), j(e.potential_energy_change_j)));
        out.push((
            "closure".into(),
            format!(
                "{:.3} J ({:.4} % of the largest term)",
                e.closure_j,
                100.0 * e.closure_relative
            ),
        ));
        if let Some(w) = e.water_work_j {
            out.push(("work on the water W_O + wake".into(), j(w)));
        }
        if let Some(x) = e.joint_work_over_water_work {
            out.push(("joint work / water work".into(), format!("{x:.3}")));
        }
    }
    if let Some(rr) = &r.residual_reduction {
        out.push((
            "residual reduction".into(),
            if rr.passes > 0 && !rr.applied {
                format!(
                    "{} pass(es), not applied: the path would move beyond the limits",
                    rr.passes
                )
            } else {
                format!("{} pass(es)", rr.passes)
            },
        ));
        out.push((
            "  root force RMS before → after".into(),
            format!(
                "{:.1} → {:.1} N",
                rr.force_rms_before_n, rr.force_rms_after_n
            ),
        ));
        out.push((
            "  root moment RMS (less trim)".into(),
            format!(
                "{:.1} → {:.1} N·m",
                rr.moment_rms_before_nm, rr.moment_rms_after_nm
            ),
        ));
        out.push((
            "  path changed by (max)".into(),
            format!(
                "{:.1} mm, {:.2}°",
                1000.0 * rr.max_translation_m,
                rr.max_rotation_rad.to_degrees()
            ),
        ));
        out.push((
            "  trim moment".into(),
            match rr.trim_capacity_nm {
                Some(c) => format!("{:.1} N·m (hands can hold ≈ {c:.0})", rr.trim_moment_nm),
                None => format!("{:.1} N·m", rr.trim_moment_nm),
            },
        ));
    }
    out
}

pub fn details(ui: &mut egui::Ui, r: &Results, id: &str) {
    let l = lines(r);
    if l.is_empty() {
        return;
    }
    egui::CollapsingHeader::new("energy balance and residual reduction")
        .id_salt(id)
        .show(ui, |ui| {
            egui::Grid::new(format!("{id}-grid"))
                .striped(true)
                .num_columns(2)
                .show(ui, |ui| {
                    for (k, v) in &l {
                        ui.label(k);
                        ui.label(v);
                        ui.end_row();
                    }
                });
        });
}
