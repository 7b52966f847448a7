//! What a run folder holds against what its `run.json` says: a file
//! deleted, emptied or cut after the run was finished is found here, so
//! that `poolside inspect` never calls a damaged run complete and `solve`
//! can refuse files that do not match each other.

use crate::run::imu::{IMU_SUMMARY_FILE, ImuSummary};
use crate::run::layout::{DAQ_FILE, SIGNALS_FILE};
use crate::run::layout::{VIDEO_FILE, VIDEO_FRAMES_FILE};
use crate::run::store::{DaqTable, RunMeta, read_frame_list};
use crate::video::avi::AviReader;
use std::path::Path;

/// Whether `name` holds bytes; else says in `out` that it is missing or
/// empty, against what run.json (or imu.json) says it `holds`.
fn present(dir: &Path, name: &str, says: &str, out: &mut Vec<String>) -> bool {
    let why = match std::fs::metadata(dir.join(name)) {
        Err(_) => "missing",
        Ok(m) if m.len() == 0 => "empty",
        Ok(_) => return true,
    };
    out.push(format!("{name} is {why} ({says})"));
    false
}

/// Everything found wrong, in words (empty: the folder matches run.json).
pub fn check_run_files(dir: &Path, meta: &RunMeta) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(d) = &meta.daq {
        let says = format!("run.json says {} samples", d.samples);
        if present(dir, DAQ_FILE, &says, &mut out) {
            match DaqTable::read(&dir.join(DAQ_FILE), true) {
                Err(e) => out.push(format!("{DAQ_FILE} cannot be read: {e}")),
                Ok(t) => {
                    let recorded = meta.recovery.as_ref().map_or(0, |r| r.damaged_lines.count);
                    if t.damaged.count > recorded {
                        out.push(format!(
                            "{DAQ_FILE} has {} damaged lines (first {})",
                            t.damaged.count,
                            t.damaged.first.join("; ")
                        ));
                    }
                    if t.len() as u64 != d.samples {
                        out.push(format!(
                            "{DAQ_FILE} holds {} samples, run.json says {}",
                            t.len(),
                            d.samples
                        ));
                    }
                }
            }
        }
        if !dir.join(SIGNALS_FILE).exists() {
            out.push(format!(
                "{SIGNALS_FILE} (velocity and force, derived from {DAQ_FILE}) is missing"
            ));
        }
    }
    if let Some(v) = meta.video.as_ref().filter(|v| v.failed.is_none()) {
        let expected_frames = v.frames_in_file.max(v.frames);
        let says = format!("run.json says {} frames", v.frames);
        if present(dir, VIDEO_FILE, &says, &mut out) {
            match AviReader::open(&dir.join(VIDEO_FILE)) {
                Err(e) => out.push(format!("{VIDEO_FILE} cannot be read: {e}")),
                Ok(r) => {
                    if r.frame_count() as u64 != expected_frames {
                        out.push(format!(
                            "{VIDEO_FILE} holds {} whole frames, run.json says {expected_frames}",
                            r.frame_count()
                        ));
                    }
                    if r.repaired && !v.repaired {
                        out.push(format!(
                            "{VIDEO_FILE} has lost its index (cut short after the run was finished)"
                        ));
                    }
                }
            }
        }
        match read_frame_list(&dir.join(VIDEO_FRAMES_FILE)) {
            Err(e) => out.push(format!("{VIDEO_FRAMES_FILE}: {e}")),
            Ok(l) => {
                let listed = if v.frames_listed > 0 {
                    v.frames_listed
                } else {
                    v.frames
                };
                if l.rows.len() as u64 != listed {
                    out.push(format!(
                        "{VIDEO_FRAMES_FILE} lists {} frames, run.json says {listed}",
                        l.rows.len()
                    ));
                }
                if l.damaged.count > v.list_damaged.count {
                    out.push(format!(
                        "{VIDEO_FRAMES_FILE} has {} damaged rows (first {})",
                        l.damaged.count,
                        l.damaged.first.join("; ")
                    ));
                }
            }
        }
    }
    if dir.join(IMU_SUMMARY_FILE).exists() {
        match ImuSummary::load(dir) {
            Err(e) => out.push(format!("{IMU_SUMMARY_FILE}: {e}")),
            Ok(s) => {
                for x in &s.sensors {
                    let says = format!("imu.json says {} samples", x.samples);
                    if !present(dir, &x.file, &says, &mut out) {
                        continue;
                    }
                    match std::fs::read(dir.join(&x.file)) {
                        Err(e) => out.push(format!("{} cannot be read: {e}", x.file)),
                        Ok(b) => {
                            // Rows less the header; a cut last row counts.
                            let rows = b.split(|&c| c == b'\n').filter(|l| !l.is_empty()).count();
                            let rows = rows.saturating_sub(1) as u64;
                            // After a write failure imu.json also counts
                            // the rows that were waiting when the disk
                            // refused (run.json's write_failure says how
                            // many were lost).
                            if rows < x.samples && meta.write_failure.is_none() {
                                out.push(format!(
                                    "{} holds {rows} rows, imu.json says {} samples",
                                    x.file, x.samples
                                ));
                            }
                        }
                    }
                }
            }
        }
    }
    out
}
