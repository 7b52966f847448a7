//! Exports: the feedback screen as a figure (PNG 2400 px wide, SVG, and a
//! one-page PDF report; `figure`), run data as CSV with time from the
//! run's start beside the session clock, the database as a spreadsheet,
//! the run's video clip. Everything here runs on a job thread.

mod figure;
mod pdf;

pub use figure::{FeedbackFigure, FigLine, FigRow, PNG_HEIGHT, PNG_WIDTH};

use super::browser::RunEntry;
use crate::model::quality::Verdict;
use crate::run::layout::SIGNALS_FILE;
use crate::run::results::{Figure, Results};
use std::path::{Path, PathBuf};

/// Writes the run's signals as `<run>_signals.csv` with `t_s` from the
/// run's start (its first sample) and the session clock beside it as
/// `t_session_s`; where the run was solved, also `<run>_results.csv` with
/// the headline figures and the verdict (an invalid result's values left
/// empty).
pub fn run_csv(dir: &Path, run_id: &str, out: &Path) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let from = dir.join(SIGNALS_FILE);
    let text = std::fs::read_to_string(&from).map_err(|e| format!("{}: {e}", from.display()))?;
    let to = out.join(format!("{run_id}_signals.csv"));
    std::fs::write(&to, signals_from_start(&text)).map_err(|e| format!("{}: {e}", to.display()))?;
    let mut files = vec![to];
    if let Some(r) = super::rundata::read_results(dir) {
        let p = out.join(format!("{run_id}_results.csv"));
        std::fs::write(&p, results_csv(&r)).map_err(|e| format!("{}: {e}", p.display()))?;
        files.push(p);
    }
    Ok(files)
}

/// signals.csv (first column `t_s` on the session clock) with a first
/// column of time from the first sample and the session clock renamed
/// `t_session_s`. A row whose time does not parse is kept, its new cell
/// empty.
pub fn signals_from_start(text: &str) -> String {
    let mut lines = text.lines();
    let Some(header) = lines.next() else {
        return String::new();
    };
    let rest = header.strip_prefix("t_s").unwrap_or(header);
    let mut out = String::with_capacity(text.len() + text.len() / 6);
    out.push_str("t_s,t_session_s");
    out.push_str(rest);
    out.push('\n');
    let mut start = None;
    for line in lines {
        let t = line
            .split(',')
            .next()
            .and_then(|c| c.trim().parse::<f64>().ok());
        if let Some(t) = t {
            let s0 = *start.get_or_insert(t);
            out.push_str(&format!("{:.6},", t - s0));
        } else {
            out.push(',');
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// The headline figures as CSV: figure, value (SI; empty when the result
/// is invalid), verdict, reason, and the Monte Carlo's SD (SI) with its
/// repetitions where the result carries its uncertainty (else empty).
pub fn results_csv(r: &Results) -> String {
    let q = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    let mut s = String::from("figure,value,verdict,reason,sd,n\n");
    for f in Figure::HEADLINE {
        let v = r.quality.verdict_of(f);
        let (sd, n) = r
            .spread(f)
            .map(|(sd, n)| (sd.to_string(), n.to_string()))
            .unwrap_or_default();
        s.push_str(&format!(
            "{},{},{},{},{sd},{n}\n",
            q(f.column()),
            r.trusted(f).map(|x| x.to_string()).unwrap_or_default(),
            v.as_str(),
            q(&if v == Verdict::Valid {
                String::new()
            } else {
                r.quality.reason_of(f)
            })
        ));
    }
    s
}

/// The clip from in to out (times from the run's start) with the velocity
/// and cursor burned in (`video::clip`), as AVI, and MP4 through ffmpeg
/// when `mp4`.
pub fn video_clip(
    dir: &Path,
    run_id: &str,
    out: &Path,
    spec: crate::video::clip::ClipSpec,
    mp4: bool,
) -> Result<Vec<PathBuf>, String> {
    let (clip, mp4) =
        crate::video::clip::export(dir, run_id, out, &spec, mp4).map_err(|e| e.to_string())?;
    Ok([Some(clip.avi), mp4].into_iter().flatten().collect())
}

pub const XLSX_COLUMNS: [&str; 34] = [
    "session",
    "run",
    "athlete",
    "description",
    "comments",
    "created",
    "status",
    "duration (s)",
    "tow speed (m/s)",
    "mean velocity (m/s)",
    "SD velocity (m/s)",
    "min velocity (m/s)",
    "max velocity (m/s)",
    "distance (m)",
    "mean force (N)",
    "SD force (N)",
    "sync verified",
    "sync offset (ms)",
    "calibration",
    "window from (s)",
    "window to (s)",
    "window mean velocity (m/s)",
    "mean thrust (N)",
    "peak thrust (N)",
    "useful work W_O (J)",
    "muscle work W_M (J)",
    "propulsive efficiency",
    "Strouhal number",
    "kick frequency (Hz)",
    "kick amplitude (m)",
    "mean largest activity",
    "cost per metre C_S (J/m)",
    "result verdict",
    "result reason",
];

/// The database as a spreadsheet: one row per run, headline figures.
pub fn database_xlsx(entries: &[RunEntry], path: &Path) -> Result<(), String> {
    use rust_xlsxwriter::{Format, Workbook};
    let e = |x: rust_xlsxwriter::XlsxError| x.to_string();
    let mut wb = Workbook::new();
    let ws = wb.add_worksheet();
    ws.set_name("runs").map_err(e)?;
    let bold = Format::new().set_bold();
    for (c, h) in XLSX_COLUMNS.iter().enumerate() {
        ws.write_string_with_format(0, c as u16, *h, &bold)
            .map_err(e)?;
    }
    for (i, en) in entries.iter().enumerate() {
        let r = (i + 1) as u32;
        let m = &en.meta;
        let s = &m.summary;
        let text = [
            en.session.clone(),
            m.run_id.clone(),
            m.athlete_id.clone(),
            m.description.clone(),
            m.comments.clone(),
            m.created_wall.clone(),
            format!("{:?}", m.status).to_lowercase(),
        ];
        for (c, t) in text.iter().enumerate() {
            ws.write_string(r, c as u16, t).map_err(e)?;
        }
        let nums = [
            Some(m.duration_s),
            m.tow_speed_m_s,
            s.mean_velocity_m_s,
            s.sd_velocity_m_s,
            s.min_velocity_m_s,
            s.max_velocity_m_s,
            s.distance_m,
            s.mean_force_n,
            s.sd_force_n,
        ];
        for (k, v) in nums.iter().enumerate() {
            if let Some(v) = v.filter(|x| x.is_finite()) {
                ws.write_number(r, (7 + k) as u16, v).map_err(e)?;
            }
        }
        ws.write_boolean(r, 16, m.sync.verified).map_err(e)?;
        if let Some(o) = m.sync.offset_mean_ms {
            ws.write_number(r, 17, o).map_err(e)?;
        }
        ws.write_string(r, 18, &m.calibration.id).map_err(e)?;
        if let Some(w) = &m.mean_window {
            ws.write_number(r, 19, w.from_s).map_err(e)?;
            ws.write_number(r, 20, w.to_s).map_err(e)?;
            if let Some(v) = w.mean_velocity_m_s {
                ws.write_number(r, 21, v).map_err(e)?;
            }
        }
        // The default solve's headline figures, where the run was solved;
        // an invalid result's cells stay empty, and its verdict says why.
        if let Some(res) = en
            .results
            .clone()
            .or_else(|| super::rundata::read_results(&en.dir))
        {
            for (k, f) in Figure::HEADLINE.iter().enumerate() {
                if let Some(v) = res.trusted(*f) {
                    ws.write_number(r, (22 + k) as u16, v).map_err(e)?;
                }
            }
            ws.write_string(r, 32, res.verdict().as_str()).map_err(e)?;
            ws.write_string(r, 33, res.quality.reason()).map_err(e)?;
        }
    }
    ws.set_freeze_panes(1, 0).map_err(e)?;
    ws.autofit();
    wb.save(path).map_err(e)
}
