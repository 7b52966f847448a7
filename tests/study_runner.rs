//! The study runner (issue 16, point 5): a study folder resumed after an
//! interruption, split into shards and merged, run on 1 or 2 threads —
//! always to the same bytes of `evaluations.csv` as one uninterrupted
//! local run; a folder of other settings refused; a damaged evaluation
//! file named; and `poolside study` end to end on the virtual swimmer.

use poolside::study::runner::{
    self, RunOptions, RunReport, load_evaluations, missing_shards, read_shard_records, run_study,
};
use poolside::study::sweep::{Sweep, SweepSettings};
use poolside::study::{BaseRun, Evaluation, Plan, Study, StudyError, Task, seed_for};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// The virtual swimmer's true kinematics, 3 kicks: a real solve, small.
fn base() -> Arc<BaseRun> {
    static B: OnceLock<Arc<BaseRun>> = OnceLock::new();
    B.get_or_init(|| {
        let input =
            poolside::bench::synthetic_solve_input_for(3, poolside::sim::swimmer::Technique::T1);
        Arc::new(BaseRun::solve(input).expect("the virtual swimmer solves"))
    })
    .clone()
}

/// 2 × 2 × 2 = 8 evaluations.
fn settings() -> SweepSettings {
    SweepSettings {
        strength_scale: vec![0.8, 1.25],
        cutoff_per_kick: vec![2.5, 3.5],
        rho_kg_m3: vec![998.0, 1025.0],
        figure: "mean_thrust_n".into(),
    }
}

fn sweep() -> Sweep {
    Sweep::new(settings(), base(), 11).unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "poolside-study-runner-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn opts(threads: usize) -> RunOptions {
    RunOptions {
        threads: Some(threads),
        ..Default::default()
    }
}

fn run(study: &dyn Study, dir: &Path, o: &RunOptions) -> Result<RunReport, StudyError> {
    run_study(study, dir, o, &mut |_| {})
}

fn csv(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("evaluations.csv")).unwrap()
}

/// One uninterrupted local run on 2 threads: what every other way of
/// running the same study must reproduce byte for byte.
fn reference() -> &'static (PathBuf, String) {
    static R: OnceLock<(PathBuf, String)> = OnceLock::new();
    R.get_or_init(|| {
        let d = tmp("reference");
        let r = run(&sweep(), &d, &opts(2)).unwrap();
        assert!(r.finished && r.evaluated == 8 && r.total == 8, "{r:?}");
        (d.clone(), csv(&d))
    })
}

#[test]
fn the_table_has_a_row_per_grid_point_and_thrust_scales_with_density() {
    let (dir, table) = reference();
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 9, "{table}");
    let head: Vec<&str> = lines[0].split(',').collect();
    for c in [
        "index",
        "case",
        "seed",
        "strength_scale",
        "cutoff_per_kick",
        "rho_kg_m3",
        "mean_thrust_n",
        "muscle_work_j",
        "verdict",
        "error",
    ] {
        assert!(head.contains(&c), "no column {c}: {head:?}");
    }
    // Wall times stay out of the reproducible table.
    assert!(
        !head.contains(&"seconds") && !head.contains(&"solve_seconds"),
        "{head:?}"
    );
    assert!(dir.join("summary.md").exists() && dir.join("sweep.png").exists());
    let done = load_evaluations(dir).unwrap();
    assert_eq!(
        done.iter().map(|e| e.index).collect::<Vec<_>>(),
        (0..8).collect::<Vec<_>>()
    );
    for e in &done {
        assert!(e.error.is_none(), "{e:?}");
        assert_eq!(e.seed, seed_for(11, e.index));
    }
    // Lighthill's thrust is the water's density times a function of the
    // kinematics alone: at 1025 against 998 kg/m³ (same strength, same
    // cutoff) it must scale by exactly 1025/998; only rounding differs
    // (1e-9 relative). The muscles do not feed back into the thrust.
    let get = |s: f64, c: f64, r: f64| {
        done.iter()
            .find(|e| {
                e.inputs["strength_scale"] == s
                    && e.inputs["cutoff_per_kick"] == c
                    && e.inputs["rho_kg_m3"] == r
            })
            .unwrap()
    };
    for s in [0.8, 1.25] {
        for c in [2.5, 3.5] {
            let (a, b) = (get(s, c, 998.0), get(s, c, 1025.0));
            let ratio = b.outputs["mean_thrust_n"] / a.outputs["mean_thrust_n"];
            assert!(
                (ratio - 1025.0 / 998.0).abs() < 1e-9,
                "thrust ratio {ratio} at s={s} c={c}"
            );
        }
        // The strength scale acts on the muscles only: the same thrust.
        let (a, b) = (get(0.8, 2.5, 998.0), get(1.25, 2.5, 998.0));
        assert!(
            (a.outputs["mean_thrust_n"] - b.outputs["mean_thrust_n"]).abs()
                <= 1e-12 * a.outputs["mean_thrust_n"].abs()
        );
    }
    // The min/max recruitment is homogeneous in the strengths: scaled by
    // k, the same muscle forces are met at activities divided by k, so the
    // peak activity × k is the same at 0.8 and 1.25 (the solver's
    // refinement reaches ~1e-12; 1e-9 relative).
    let (weak, strong) = (get(0.8, 3.5, 998.0), get(1.25, 3.5, 998.0));
    let (a, b) = (
        0.8 * weak.outputs["mean_max_activity"],
        1.25 * strong.outputs["mean_max_activity"],
    );
    assert!(
        (a - b).abs() <= 1e-9 * a,
        "activity × strength {a} (×0.8) vs {b} (×1.25)"
    );
}

#[test]
fn one_thread_gives_the_same_bytes_as_two() {
    let d = tmp("one-thread");
    let r = run(&sweep(), &d, &opts(1)).unwrap();
    assert!(r.finished);
    assert_eq!(csv(&d), reference().1);
}

#[test]
fn an_interrupted_study_resumes_to_the_same_table() {
    let d = tmp("interrupted");
    let cancel = Arc::new(AtomicBool::new(false));
    let o = RunOptions {
        threads: Some(2),
        cancel: Some(cancel.clone()),
        ..Default::default()
    };
    let c = cancel.clone();
    let r = run_study(&sweep(), &d, &o, &mut |p| {
        if p.done >= 3 {
            c.store(true, Ordering::SeqCst);
        }
    });
    assert!(matches!(r, Err(StudyError::Interrupted { .. })), "{r:?}");
    let kept = load_evaluations(&d).unwrap().len();
    // Cancelled after 3: those in flight finish (how many depends on the
    // threads' timing), the rest do not start.
    assert!((3..8).contains(&kept), "{kept} kept");
    assert!(!d.join("evaluations.csv").exists());
    let r = run(&sweep(), &d, &opts(2)).unwrap();
    assert_eq!(r.evaluated, 8 - kept, "only the missing ones run again");
    assert!(r.finished);
    assert_eq!(csv(&d), reference().1);
}

#[test]
fn three_shards_in_turn_then_merge_give_the_local_table() {
    let d = tmp("shards");
    for i in 0..3 {
        let r = run(
            &sweep(),
            &d,
            &RunOptions {
                shard: Some((i, 3)),
                threads: Some(1),
                ..Default::default()
            },
        )
        .unwrap();
        let share = (0..8).filter(|k| k % 3 == i).count();
        assert_eq!(r.evaluated, share, "shard {i}");
        assert!(!r.finished && r.stopped.is_some(), "{r:?}");
        assert!(
            !d.join("evaluations.csv").exists(),
            "a shard leaves the table to merge"
        );
        if i == 1 {
            let missing = missing_shards(&d).unwrap();
            assert_eq!(missing.len(), 1, "{missing:?}");
            assert!(missing[0].contains("shard 2/3"), "{missing:?}");
        }
    }
    assert!(missing_shards(&d).unwrap().is_empty());
    let recs = read_shard_records(&d).unwrap();
    assert_eq!(
        recs.iter().map(|r| r.indices.clone()).collect::<Vec<_>>(),
        [vec![0, 3, 6], vec![1, 4, 7], vec![2, 5]]
    );
    let r = run(&sweep(), &d, &opts(2)).unwrap();
    assert_eq!(r.evaluated, 0, "the merge runs nothing again");
    assert!(r.finished);
    assert_eq!(csv(&d), reference().1);
}

#[test]
fn a_folder_of_other_settings_is_refused() {
    let d = tmp("other-settings");
    let cancel = Arc::new(AtomicBool::new(false));
    let c = cancel.clone();
    let o = RunOptions {
        threads: Some(1),
        cancel: Some(cancel),
        ..Default::default()
    };
    let r = run_study(&sweep(), &d, &o, &mut |p| {
        if p.done >= 1 {
            c.store(true, Ordering::SeqCst);
        }
    });
    assert!(matches!(r, Err(StudyError::Interrupted { .. })), "{r:?}");
    // Other settings in study.json's folder.
    let mut other = settings();
    other.rho_kg_m3 = vec![1000.0, 1025.0];
    let e = run(&Sweep::new(other, base(), 11).unwrap(), &d, &opts(1)).unwrap_err();
    assert!(e.to_string().contains("holds another study"), "{e}");
    assert!(e.to_string().contains("settings"), "{e}");
    // An evaluation that is not what these settings plan (study.json
    // agrees, the file does not): named, and refused.
    let first = load_evaluations(&d).unwrap()[0].clone();
    let path = runner::evaluation_path(&d, first.index);
    let mut forged = first.clone();
    forged.inputs.insert("strength_scale".into(), 5.0);
    std::fs::write(&path, serde_json::to_vec(&forged).unwrap()).unwrap();
    let e = run(&sweep(), &d, &opts(1)).unwrap_err();
    assert!(matches!(e, StudyError::Settings(_)), "{e:?}");
    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
    assert!(e.to_string().contains("other settings"), "{e}");
}

#[test]
fn a_damaged_evaluation_file_is_named_and_rerun_once_deleted() {
    let d = tmp("damaged");
    let cancel = Arc::new(AtomicBool::new(false));
    let c = cancel.clone();
    let o = RunOptions {
        threads: Some(1),
        cancel: Some(cancel),
        ..Default::default()
    };
    let _ = run_study(&sweep(), &d, &o, &mut |p| {
        if p.done >= 2 {
            c.store(true, Ordering::SeqCst);
        }
    });
    let kept = load_evaluations(&d).unwrap();
    assert!((2..8).contains(&kept.len()), "{} kept", kept.len());
    let e = kept[1].clone();
    let path = runner::evaluation_path(&d, e.index);
    std::fs::write(&path, b"{\"index\": 1, \"outp").unwrap();
    let err = run(&sweep(), &d, &opts(2)).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("delete it"),
        "{msg}"
    );
    // A write's temporary file (a kill mid-write) is not an evaluation.
    std::fs::write(
        runner::evaluations_dir(&d).join(".000007.json.tmp-1"),
        b"{\"ind",
    )
    .unwrap();
    std::fs::remove_file(&path).unwrap();
    let r = run(&sweep(), &d, &opts(2)).unwrap();
    assert_eq!(
        r.evaluated,
        8 - kept.len() + 1,
        "the deleted one and the rest"
    );
    assert_eq!(csv(&d), reference().1);
}

/// An adaptive study without solves: a first batch of 4, then a second
/// of 2 placed from the first's outputs (the best two, nudged).
struct Stages;

impl Study for Stages {
    fn kind(&self) -> &'static str {
        "stages"
    }
    fn settings_json(&self) -> serde_json::Value {
        serde_json::json!({"first": 4, "second": 2})
    }
    fn budget(&self) -> Option<usize> {
        Some(6)
    }
    fn plan(&self, done: &[Evaluation]) -> Plan {
        let task = |index: usize, x: f64| Task {
            index,
            case: if index < 4 {
                "first".into()
            } else {
                "second".into()
            },
            seed: seed_for(5, index),
            inputs: [("x".to_string(), x)].into(),
        };
        if done.iter().filter(|e| e.index < 4).count() < 4 {
            return Plan::Evaluate((0..4).map(|i| task(i, i as f64 * 0.7)).collect());
        }
        if done.len() >= 6 {
            return Plan::Finished;
        }
        let mut best: Vec<&Evaluation> = done[..4].iter().collect();
        best.sort_by(|a, b| a.outputs["y"].total_cmp(&b.outputs["y"]));
        Plan::Evaluate(
            (0..2)
                .map(|k| task(4 + k, best[k].inputs["x"] + 0.1))
                .collect(),
        )
    }
    fn evaluate(&self, t: &Task) -> Evaluation {
        let x = t.inputs["x"];
        let mut rng = poolside::rng::Rng::new(t.seed);
        Evaluation {
            index: t.index,
            case: t.case.clone(),
            seed: t.seed,
            inputs: t.inputs.clone(),
            outputs: [("y".to_string(), (x - 1.0).powi(2) + 1e-3 * rng.normal())].into(),
            verdict: "valid".into(),
            ..Default::default()
        }
    }
    fn summarise(&self, done: &[Evaluation], dir: &Path) -> Result<String, StudyError> {
        let s = format!("{} evaluations\n", done.len());
        std::fs::write(dir.join("summary.md"), &s).unwrap();
        Ok(s)
    }
}

#[test]
fn an_adaptive_study_shards_its_first_batch_and_merge_runs_the_rest() {
    let local = tmp("stages-local");
    let r = run(&Stages, &local, &opts(2)).unwrap();
    assert!(r.finished && r.evaluated == 6, "{r:?}");
    let d = tmp("stages-shards");
    // In turn: shard 0 does its half of the first batch and stops (the
    // rest is shard 1's); shard 1 then finds the first batch its own to
    // finish, so it goes on to its share of the second (index 5) and stops
    // at index 4, shard 0's. The merge does that last one.
    let mut runs = Vec::new();
    for i in 0..2 {
        let r = run(
            &Stages,
            &d,
            &RunOptions {
                shard: Some((i, 2)),
                threads: Some(2),
                ..Default::default()
            },
        )
        .unwrap();
        let why = r.stopped.clone().unwrap();
        assert!(
            why.contains("only a study's first batch can be sharded"),
            "{why}"
        );
        runs.push(r.evaluated);
    }
    assert_eq!(runs, [2, 3]);
    let have: Vec<usize> = load_evaluations(&d)
        .unwrap()
        .iter()
        .map(|e| e.index)
        .collect();
    assert_eq!(have, [0, 1, 2, 3, 5]);
    let r = run(&Stages, &d, &opts(2)).unwrap();
    assert_eq!(
        r.evaluated, 1,
        "the merge runs what is left of the second stage"
    );
    assert_eq!(csv(&d), csv(&local));
    assert!(csv(&d).lines().count() == 7);
}

fn poolside(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_poolside"))
        .args(args)
        .output()
        .unwrap();
    eprintln!(
        "poolside {}\n{}{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A PNG's chunks with their CRCs checked (what a decoder checks before
/// inflating); returns (width, height, total IDAT bytes).
fn png_chunks(png: &[u8]) -> (u32, u32, usize) {
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    let (mut at, mut dims, mut idat, mut end) = (8, None, 0, false);
    while at + 12 <= png.len() {
        let len = u32::from_be_bytes(png[at..at + 4].try_into().unwrap()) as usize;
        let kind = &png[at + 4..at + 8];
        let data = &png[at + 8..at + 8 + len];
        let crc = u32::from_be_bytes(png[at + 8 + len..at + 12 + len].try_into().unwrap());
        assert_eq!(
            crc,
            crc32(&png[at + 4..at + 8 + len]),
            "CRC of {}",
            String::from_utf8_lossy(kind)
        );
        match kind {
            b"IHDR" => {
                dims = Some((
                    u32::from_be_bytes(data[0..4].try_into().unwrap()),
                    u32::from_be_bytes(data[4..8].try_into().unwrap()),
                ))
            }
            b"IDAT" => idat += len,
            b"IEND" => end = true,
            _ => {}
        }
        at += 12 + len;
    }
    assert!(end, "no IEND");
    let (w, h) = dims.expect("IHDR");
    (w, h, idat)
}

#[test]
fn the_command_line_end_to_end() {
    let root = tmp("cli");
    let d = root.join("sweep");
    let ds = d.display().to_string();
    let grid = [
        "--virtual",
        "t1",
        "--kicks",
        "3",
        "--seed",
        "3",
        "--strength-scale",
        "0.8,1.25",
        "--rho",
        "998,1025",
    ];
    let mut args = vec!["study", "sweep", "--out", ds.as_str(), "--threads", "2"];
    args.extend(grid);
    let out = poolside(&args);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("4 evaluations here (0 failed)"));
    for f in [
        "study.json",
        "evaluations/000000.json",
        "evaluations/000003.json",
        "evaluations.csv",
        "evaluations.jsonl",
        "summary.md",
        "sweep.png",
        "sweep.svg",
    ] {
        assert!(d.join(f).exists(), "no {f}");
    }
    let meta = runner::read_meta(&d).unwrap();
    assert_eq!((meta.kind.as_str(), meta.seed), ("sweep", Some(3)));
    assert_eq!(
        meta.base,
        serde_json::json!({"source": "virtual", "technique": "t1", "kicks": 3, "dynamics": "forward"})
    );
    let table = csv(&d);
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 5, "{table}");
    let head: Vec<&str> = lines[0].split(',').collect();
    assert_eq!(
        &head[..5],
        ["index", "case", "seed", "rho_kg_m3", "strength_scale"]
    );
    assert!(head.contains(&"mean_thrust_n"));
    assert_eq!(
        std::fs::read_to_string(d.join("evaluations.jsonl"))
            .unwrap()
            .lines()
            .count(),
        4
    );
    let summary = std::fs::read_to_string(d.join("summary.md")).unwrap();
    assert!(
        summary.contains("| # | strength_scale | rho_kg_m3 | mean_thrust_n | verdict |"),
        "{summary}"
    );
    assert_eq!(
        summary
            .lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| #"))
            .count(),
        4
    );
    let (w, h, idat) = png_chunks(&std::fs::read(d.join("sweep.png")).unwrap());
    assert_eq!((w, h), (1600, 1000));
    assert!(idat > 1000, "{idat} bytes of image data");
    let svg = std::fs::read_to_string(d.join("sweep.svg")).unwrap();
    assert!(
        svg.contains("mean_thrust_n against strength_scale") && svg.contains("rho_kg_m3=998"),
        "SVG lacks title or key"
    );

    // Resuming a finished study runs nothing.
    let out = poolside(&["study", "run", ds.as_str()]);
    assert!(
        out.status.success() && String::from_utf8_lossy(&out.stdout).contains("0 evaluations here")
    );
    let out = poolside(&["study", "status", ds.as_str()]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("evaluations: 4 finished (0 failed)"));

    // The Slurm path without Slurm: the scripts, then their commands by hand.
    let s = root.join("slurm");
    let ss = s.display().to_string();
    let mut args = vec![
        "study",
        "sweep",
        "--out",
        ss.as_str(),
        "--slurm",
        "--shards",
        "2",
        "--cpus-per-task",
        "1",
        "--time",
        "00:10:00",
    ];
    args.extend(grid);
    let out = poolside(&args);
    assert!(out.status.success());
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(
        printed.contains("sbatch --parsable") && printed.contains("--dependency=afterok:"),
        "{printed}"
    );
    let script = std::fs::read_to_string(s.join("slurm/study.sbatch")).unwrap();
    assert!(
        script.contains("#SBATCH --array=0-1") && script.contains(env!("CARGO_BIN_EXE_poolside")),
        "{script}"
    );
    assert!(
        load_evaluations(&s).unwrap().is_empty(),
        "--slurm runs nothing here"
    );
    assert!(
        poolside(&[
            "study",
            "run",
            "--shard",
            "0/2",
            "--threads",
            "1",
            ss.as_str()
        ])
        .status
        .success()
    );
    let out = poolside(&["study", "merge", ss.as_str()]);
    assert!(
        !out.status.success(),
        "merge refuses while shard 1/2 is missing"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("shard 1/2 has not finished"));
    assert!(
        poolside(&[
            "study",
            "run",
            "--shard",
            "1/2",
            "--threads",
            "1",
            ss.as_str()
        ])
        .status
        .success()
    );
    assert!(poolside(&["study", "merge", ss.as_str()]).status.success());
    assert_eq!(csv(&s), table, "sharded by hand = local");

    // The same folder with other settings is refused.
    let out = poolside(&[
        "study",
        "sweep",
        "--out",
        ds.as_str(),
        "--virtual",
        "t1",
        "--kicks",
        "3",
        "--seed",
        "3",
        "--rho",
        "1000",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("holds another study"));
    let _ = std::fs::remove_dir_all(&root);
}
