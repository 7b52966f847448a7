//! A solve's outputs written into a folder: `results.json` and the series.

use crate::body::Joint;
use crate::model::chain::SolveOutput;
use crate::run::results::Results;
use std::path::{Path, PathBuf};

/// Muscle-step series per sample (see [`muscle_series_csv`]).
pub const MUSCLES_FILE: &str = "muscles.csv";
/// One JSON recruitment problem and its solution per line, when kept.
pub const PROBLEMS_FILE: &str = "recruitment_problems.jsonl";

/// Writes `results.json` and the series into `dir`: `thrust.csv`,
/// `segment_forces.csv`, `joint_angles.csv`, `kinematics.csv` (the points
/// used, metres), `kicks.csv`; with the muscle step `muscles.csv`,
/// `muscle_forces.csv` and, when kept, `recruitment_problems.jsonl`.
/// Returns the paths.
pub fn write_outputs(dir: &Path, out: &SolveOutput) -> Result<Vec<PathBuf>, String> {
    use std::fmt::Write as _;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut written = Vec::new();
    // The series are derived (a re-solve makes them again): replaced
    // atomically without waiting for the disk; results.json, written last,
    // is synced (measured: 0.117 → 0.101 s of writing after a 10 s run).
    let mut put = |name: &str, text: String| -> Result<(), String> {
        let p = dir.join(name);
        crate::files::write_replace(&p, text.as_bytes()).map_err(|e| e.to_string())?;
        written.push(p);
        Ok(())
    };
    let r = &out.lighthill;
    let mut s = String::from(
        "t_s,thrust_n,tail_thrust_n,side_force_n,speed_m_s,useful_power_w,wake_power_w\n",
    );
    for i in 0..r.t_s.len() {
        let _ = writeln!(
            s,
            "{:.5},{:.4},{:.4},{:.4},{:.5},{:.4},{:.4}",
            r.t_s[i],
            r.thrust_n[i],
            r.tail_thrust_n[i],
            r.side_force_n[i],
            r.speed_m_s[i],
            r.useful_power_w[i],
            r.wake_power_w[i]
        );
    }
    put("thrust.csv", s)?;
    let mut s = String::from("t_s");
    for seg in &r.segments {
        let n = &seg.name;
        let _ = write!(
            s,
            ",{n}_positive_n,{n}_positive_centre_a_m,{n}_negative_n,{n}_negative_centre_a_m,{n}_thrust_n"
        );
    }
    s.push('\n');
    let c = |v: Option<f64>| v.map(|x| format!("{x:.5}")).unwrap_or_default();
    for i in 0..r.t_s.len() {
        let _ = write!(s, "{:.5}", r.t_s[i]);
        for seg in &r.segments {
            let _ = write!(
                s,
                ",{:.4},{},{:.4},{},{:.4}",
                seg.positive_force_n[i],
                c(seg.positive_centre_a_m[i]),
                seg.negative_force_n[i],
                c(seg.negative_centre_a_m[i]),
                seg.thrust_n[i]
            );
        }
        s.push('\n');
    }
    put("segment_forces.csv", s)?;
    let mut s = String::from("t_s");
    for j in Joint::ALL {
        let _ = write!(s, ",{}_deg,{}_filtered_deg", j.name(), j.name());
    }
    s.push('\n');
    for i in 0..out.angles.t_s.len() {
        let _ = write!(s, "{:.5}", out.angles.t_s[i]);
        for j in Joint::ALL {
            let _ = write!(
                s,
                ",{:.4},{:.4}",
                out.angles_raw.angles[i].get(j).to_degrees(),
                out.angles.angles[i].get(j).to_degrees()
            );
        }
        s.push('\n');
    }
    put("joint_angles.csv", s)?;
    put("kinematics.csv", out.points.to_csv())?;
    let mut s = String::from(
        "index,start_s,end_s,frequency_hz,amplitude_m,mean_velocity_m_s,strouhal,mean_thrust_n,peak_thrust_n,work_out_j,positive_thrust_peaks\n",
    );
    for k in &out.kicks {
        let _ = writeln!(
            s,
            "{},{:.5},{:.5},{:.5},{:.5},{},{},{},{},{},{}",
            k.kick.index,
            k.kick.start_s,
            k.kick.end_s,
            k.kick.frequency_hz,
            k.kick.amplitude_m,
            c(k.mean_velocity_m_s),
            c(k.strouhal),
            c(k.mean_thrust_n),
            c(k.peak_thrust_n),
            c(k.work_out_j),
            k.positive_thrust_peaks
        );
    }
    put("kicks.csv", s)?;
    if let Some(m) = &out.muscles {
        put(MUSCLES_FILE, muscle_series_csv(m))?;
        let mut s = String::from("t_s");
        for n in &m.muscle_names {
            let _ = write!(s, ",{n}_force_n,{n}_activity");
        }
        s.push('\n');
        for k in 0..m.t_s.len() {
            let _ = write!(s, "{:.5}", m.t_s[k]);
            for i in 0..m.muscle_names.len() {
                let _ = write!(
                    s,
                    ",{:.3},{:.5}",
                    m.muscle_force_n[i][k], m.muscle_activity[i][k]
                );
            }
            s.push('\n');
        }
        put("muscle_forces.csv", s)?;
        if !m.problems.is_empty() {
            let mut s = m.problems.join("\n");
            s.push('\n');
            put(PROBLEMS_FILE, s)?;
        }
    }
    written.push(
        Results::from_solve(out)
            .write(dir)
            .map_err(|e| e.to_string())?,
    );
    Ok(written)
}

/// Per sample of the muscle step: largest activity, muscle power, joint
/// moments, the root's residual and the unmet moment of frames the muscles
/// could not balance (0 where balanced).
pub fn muscle_series_csv(m: &crate::model::musculoskeletal::MusculoResult) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("t_s,max_activity,muscle_power_w");
    for j in &m.joint_names {
        let _ = write!(s, ",{j}_moment_nm");
    }
    s.push_str(",residual_fx_n,residual_fz_n,residual_moment_nm,unmet_moment_nm\n");
    let mut unmet = vec![0.0; m.t_s.len()];
    for &(k, u) in &m.infeasible {
        if let Some(x) = unmet.get_mut(k) {
            *x = u;
        }
    }
    for k in 0..m.t_s.len() {
        let _ = write!(
            s,
            "{:.5},{:.5},{:.3}",
            m.t_s[k], m.max_activity[k], m.muscle_power_w[k]
        );
        for j in 0..m.joint_names.len() {
            let _ = write!(s, ",{:.4}", m.joint_moment_nm[j][k]);
        }
        let _ = writeln!(
            s,
            ",{:.4},{:.4},{:.4},{:.4}",
            m.residual_force_n[k][0], m.residual_force_n[k][1], m.residual_moment_nm[k], unmet[k]
        );
    }
    s
}
