//! `poolside inspect`: a saved run's streams, checks and figures in plain
//! words (recovering a run whose recording was cut, where it may).

use crate::run::store::DaqTable;
use crate::station::finish::{OpenState, open_run_with_warnings};
use crate::text::terminal_safe;

pub fn inspect(dir: &std::path::Path) -> Result<(), String> {
    // Every line is gathered, then printed with control characters escaped:
    // a description, a device's name or a warning must not drive the
    // terminal (an ESC sequence in a description cleared it).
    let mut out = String::new();
    macro_rules! say {
        ($($t:tt)*) => {{
            use std::fmt::Write as _;
            let _ = writeln!(out, $($t)*);
        }};
    }
    let (meta, state, warnings) = open_run_with_warnings(dir).map_err(|e| e.to_string())?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    say!("run {}  ({})", meta.run_id, dir.display());
    let status = match state {
        OpenState::Complete => "complete".to_string(),
        OpenState::RecoveredNow => {
            "RECOVERED now: the recording was cut short; rebuilt from the stream files".into()
        }
        OpenState::Recovered => "recovered (the recording was cut short)".into(),
        OpenState::Recording => "still recording (another poolside holds it)".into(),
        OpenState::RecoveredReadOnly => {
            "RECOVERED in memory only: the recording was cut short and the folder is read-only; nothing was written".into()
        }
    };
    // Files deleted, emptied or cut after the run was closed.
    let damage = match state {
        // Nothing derived is on disk yet: there is nothing to check against.
        OpenState::Recording | OpenState::RecoveredReadOnly => Vec::new(),
        _ => crate::station::verify::check_run_files(dir, &meta),
    };
    if damage.is_empty() {
        say!("  status        {status}");
    } else {
        say!(
            "  status        {status}, but DAMAGED: {} problems with its files",
            damage.len()
        );
    }
    for d in &damage {
        say!("  DAMAGED       {d}");
    }
    if let Some(c) = &meta.cut {
        say!("  cut           at {:.2} s: {}", c.at_s, c.reason);
    }
    say!("  athlete       {}   {}", meta.athlete_id, meta.description);
    say!(
        "  started       {} (session epoch {})",
        meta.created_wall,
        meta.session_epoch_wall
    );
    say!("  duration      {:.3} s", meta.duration_s);
    say!(
        "  calibration   {}{}  [{}]",
        meta.calibration.id,
        if meta.calibration.nominal {
            " (NOMINAL gains: not calibrated)"
        } else {
            ""
        },
        meta.calibration.source
    );
    if let Some(d) = &meta.daq {
        let r = &d.reader;
        say!("DAQ  {}", d.port);
        if let Some(dev) = &r.device {
            say!(
                "  device        {} serial {} firmware {} protocol v{}",
                dev.board,
                dev.serial,
                dev.firmware,
                dev.protocol
            );
        }
        say!(
            "  samples       {}  over {} s  at {} Hz",
            d.samples,
            fmt_opt(d.first_t_s.zip(d.last_t_s).map(|(a, b)| b - a), 3),
            fmt_opt(d.measured_rate_hz, 2)
        );
        if let Ok(t) = DaqTable::read(&dir.join(crate::run::layout::DAQ_FILE), true) {
            let gaps = t
                .seq
                .windows(2)
                .filter(|w| w[1] != w[0].wrapping_add(1))
                .count();
            let max_gap = t.t_s.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
            say!(
                "  gaps          {gaps} in the sequence, longest interval {:.1} ms",
                max_gap * 1e3
            );
        }
        if meta.recovery.is_some() && r.frames == 0 {
            say!(
                "  frames        the reader's counts were lost with the recorder (recovered: the samples above are what daq.csv holds)"
            );
        } else {
            say!(
                "  frames        {} good, {} missing (corrupt or lost), {} lost in outages, {} duplicate",
                r.frames,
                r.missing_frames,
                r.missing_in_outages,
                r.duplicate_frames
            );
        }
        say!(
            "  line errors   {} CRC errors, {} bad headers, {} bytes discarded, {} bad messages",
            r.crc_errors,
            r.bad_headers,
            r.bytes_discarded,
            r.bad_messages
        );
        let p = &d.plausibility;
        say!(
            "  plausibility  {} samples flagged (left out of the signals): {} timestamp jumps ({} glitch samples), {} sequence jumps, {} encoder jumps ({} bridged), {} force counts beyond the ADC; {} clock segments",
            p.flagged_samples,
            p.timestamp_jumps,
            p.timestamp_glitch_samples,
            p.sequence_jumps,
            p.encoder_jumps,
            p.encoder_steps_bridged,
            p.adc_out_of_range,
            p.clock_segments
        );
        // Graded as the operator screen grades it (clock::FitLimits).
        let fps = meta.video.as_ref().map_or(f64::NAN, |v| v.fps_nominal);
        let limits =
            crate::clock::FitLimits::for_instruments(d.measured_rate_hz.unwrap_or(f64::NAN), fps);
        for (i, f) in r.clock_fits.iter().enumerate() {
            let (g, why) = f.grade(&limits);
            say!("  clock fit {}   {f} [{}: {why}]", i + 1, g.as_str());
        }
        match &d.cut {
            Some(c) => say!(
                "  CUT           at {:.3} s: {}{}",
                c.at_s,
                c.reason,
                c.reconnected_at_s
                    .map(|r| format!("; reconnected at {r:.3} s"))
                    .unwrap_or_else(|| "; did not come back".into())
            ),
            None => say!("  cut           none"),
        }
    }
    match &meta.video {
        Some(v) => {
            say!("video    {} ({}; {})", v.file, v.source, v.format);
            say!(
                "  frames        {} at {}×{}, nominal {:.2} fps, measured {} fps, {} dropped{}",
                v.frames,
                v.width,
                v.height,
                v.fps_nominal,
                fmt_opt(v.fps_measured, 3),
                v.dropped,
                if v.repaired {
                    ", index rebuilt (file was cut short)"
                } else {
                    ""
                }
            );
            if let Some(f) = &v.failed {
                say!("  FAILED        {f}");
            }
        }
        None => say!("video    none"),
    }
    say!(
        "signals  mean velocity {} ± {} m/s, distance {} m, mean force {} N, {} LED edges",
        fmt_opt(meta.summary.mean_velocity_m_s, 3),
        fmt_opt(meta.summary.sd_velocity_m_s, 3),
        fmt_opt(meta.summary.distance_m, 3),
        fmt_opt(meta.summary.mean_force_n, 1),
        meta.summary.led_edges
    );
    say!(
        "sync     {}",
        if meta.sync.verified {
            format!(
                "LED offset {} ± {} ms from {} edges",
                fmt_opt(meta.sync.offset_mean_ms, 2),
                fmt_opt(meta.sync.offset_sd_ms, 2),
                meta.sync.edges_used
            )
        } else {
            meta.sync.reason.clone()
        }
    );
    if let Some(r) = &meta.recovery {
        say!(
            "recovery {} samples up to {} s{}",
            r.samples,
            fmt_opt(r.last_t_s, 3),
            if r.dropped_partial_line {
                " (a half-written last line was dropped)"
            } else {
                ""
            }
        );
        if !r.damaged_lines.is_empty() {
            say!(
                "  damaged       {} lines of daq.csv ({} bytes) skipped; first {}",
                r.damaged_lines.count,
                r.damaged_lines.bytes,
                r.damaged_lines.first.join("; ")
            );
        }
        if let Some(v) = &meta.video {
            say!(
                "  video         {} whole frames in {}, {} rows in {}{}{}",
                v.frames_in_file,
                v.file,
                v.frames_listed,
                v.frames_file,
                if v.index_written {
                    format!(
                        "; index written into the file, {} bytes of a half-written frame removed",
                        v.cut_bytes
                    )
                } else {
                    String::new()
                },
                if v.list_damaged.is_empty() {
                    String::new()
                } else {
                    format!("; {} damaged rows skipped", v.list_damaged.count)
                }
            );
        }
        if let Some(i) = &r.imu {
            say!("  IMUs          {i}");
        }
    }
    for w in &meta.warnings {
        say!("warning  {w}");
    }
    for line in crate::run::imu::inspect_lines(dir) {
        say!("{line}");
    }
    // The solve's headline figures with their uncertainty, where it has one.
    if let Ok(r) = crate::run::results::Results::read(dir)
        && r.uncertainty.is_some()
    {
        say!("results  {}", r.verdict().as_str());
        for line in crate::study::uncertainty::lines(&r) {
            say!("  {line}");
        }
    }
    print!("{}", terminal_safe(&out));
    if damage.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "the run's files are damaged ({} problems, listed above)",
            damage.len()
        ))
    }
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "–".into())
}
