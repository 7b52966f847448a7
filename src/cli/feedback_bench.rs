//! `poolside bench feedback`: Stop → results timed on a run recorded the
//! way `poolside record --simulate` records it (it calls [`super::record`],
//! so it lives with the command line).

/// Stop → results, stage by stage, on a freshly recorded simulated run:
/// what the app does after Stop (finish the run folder with its LED check,
/// track the video, solve, write the results), each stage timed on its own.
pub fn feedback(seconds: f64, blur: bool, repeats: usize) -> Result<(), String> {
    use super::{Cli, Command};
    use clap::Parser;
    use std::time::Instant;
    let root = std::env::temp_dir().join(format!("poolside-bench-feedback-{}", std::process::id()));
    let session = root.join("2026-12-18_bench");
    let secs = seconds.to_string();
    let mut args = vec![
        "poolside",
        "record",
        "--simulate",
        "--duration",
        &secs,
        "--technique",
        "t1",
        "--seed",
        "1",
        "--athlete",
        "B1",
        "--session",
        session.to_str().ok_or("temporary folder is not UTF-8")?,
    ];
    if blur {
        args.push("--blur");
    }
    let cli = Cli::try_parse_from(args).map_err(|e| e.to_string())?;
    let Some(Command::Record(a)) = cli.command else {
        return Err("internal: record arguments".into());
    };
    let t = Instant::now();
    let dir = super::record(&a)?;
    println!(
        "recorded {seconds} s ({}) in {:.1} s: {}",
        if blur { "blur" } else { "sharp" },
        t.elapsed().as_secs_f64(),
        dir.display()
    );
    let live = crate::video::live::frames_of(&dir);
    if let Some(l) = &live {
        println!(
            "frames analysed while recording: {} ({} skipped when the analyser was behind)",
            l.analysed(),
            l.skipped
        );
    }
    for (what, with_live) in [
        ("with the live analysis", true),
        ("decoding after Stop", false),
    ] {
        if with_live {
            match &live {
                Some(l) => crate::video::live::register(&dir, (**l).clone()),
                None => continue,
            }
        } else {
            crate::video::live::forget(&dir);
        }
        println!("{what}:");
        stages(&dir, repeats)?;
    }
    let _ = std::fs::remove_dir_all(&root);
    Ok(())
}

fn stages(dir: &std::path::Path, repeats: usize) -> Result<(), String> {
    use crate::model::chain::solve_chain;
    use crate::run::store::RunMeta;
    use crate::solve_run::{RunOverrides, input_from_run, write_outputs};
    use std::time::Instant;
    let dir = dir.to_path_buf();
    let mut rows: Vec<[f64; 6]> = Vec::new();
    for _ in 0..repeats.max(1) {
        let mut meta = RunMeta::load(&dir).map_err(|e| e.to_string())?;
        let t0 = Instant::now();
        crate::station::finish::finish_run(&dir, &mut meta, false).map_err(|e| e.to_string())?;
        meta.save(&dir).map_err(|e| e.to_string())?;
        let t1 = Instant::now();
        let input = input_from_run(&dir, &RunOverrides::default()).map_err(|e| e.to_string())?;
        let track_s = input
            .extra
            .iter()
            .find(|(k, _)| k == "tracking")
            .and_then(|(_, v)| v.get("seconds").and_then(serde_json::Value::as_f64))
            .unwrap_or(f64::NAN);
        let t2 = Instant::now();
        let out = solve_chain(&input).map_err(|e| e.to_string())?;
        let t3 = Instant::now();
        write_outputs(&dir, &out)?;
        let t4 = Instant::now();
        rows.push([
            (t1 - t0).as_secs_f64(),
            track_s,
            (t2 - t1).as_secs_f64() - track_s,
            (t3 - t2).as_secs_f64(),
            (t4 - t3).as_secs_f64(),
            (t4 - t0).as_secs_f64(),
        ]);
        println!(
            "  verdict {} · {} kicks · {} frames",
            out.quality.verdict,
            out.kicks.len(),
            out.points.frames()
        );
    }
    let names = [
        "finish run (signals, LED check)",
        "tracking (decode, detect, assign)",
        "reading the run (rest)",
        "solve (kinematics → muscles)",
        "write results",
        "total after Stop",
    ];
    println!("stage                               median s   min s   max s");
    for (k, n) in names.iter().enumerate() {
        let mut v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
        v.sort_by(f64::total_cmp);
        println!(
            "{n:<35} {:>8.3} {:>7.3} {:>7.3}",
            v[v.len() / 2],
            v[0],
            v[v.len() - 1]
        );
    }
    Ok(())
}
