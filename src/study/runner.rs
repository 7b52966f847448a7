//! The machinery every study runs on: a study folder, its evaluations run
//! in parallel (rayon) and written one file each as they finish, resumed
//! after an interruption, split into shards for a cluster's array job, and
//! gathered into one table.
//!
//! A study folder:
//!
//! ```text
//! study.json              kind, seed, settings, base run's spec, version, time
//! evaluations/NNNNNN.json one Evaluation per file, written atomically
//! shards/I-of-N.json      a shard's record of the evaluations it did
//! evaluations.csv         the table (after completion; reproducible bytes)
//! evaluations.jsonl       every Evaluation, one per line, with its timing
//! summary.md, …           whatever the study's `summarise` writes
//! ```
//!
//! Reproducibility: the same settings and seed give a byte-identical
//! `evaluations.csv` whatever the thread count, shard split or
//! interruptions. Wall times therefore stay out of it: the `seconds` of an
//! evaluation and the solver's own `solve_seconds` output are kept in the
//! per-evaluation JSON files and `evaluations.jsonl` only. The table is
//! always built from the files as read back, and the plan is always given
//! the evaluations as read back, so a resumed run sees exactly what an
//! uninterrupted one does.

use super::{Evaluation, Plan, Study, StudyError, Task};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// The schema name of `study.json`.
pub const STUDY_SCHEMA: &str = "poolside-study";
pub const STUDY_SCHEMA_VERSION: u32 = 1;

/// Outputs that measure time, not the swimmer: kept out of the table so
/// that it is reproducible to the byte.
pub const TIMING_OUTPUTS: [&str; 1] = ["solve_seconds"];

/// How to run: all of the study, or one shard of it; on how many threads;
/// with a flag that stops it between evaluations.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// `(i, n)`: only the tasks whose index % n == i (0-based i).
    pub shard: Option<(usize, usize)>,
    /// Threads of the local pool (`None`: every core).
    pub threads: Option<usize>,
    /// Set to stop after the evaluations in flight.
    pub cancel: Option<Arc<AtomicBool>>,
}

/// Where a run stands, reported after every finished evaluation.
#[derive(Debug, Clone, Default)]
pub struct Progress {
    /// Evaluations finished (of this run's target: a shard's own share).
    pub done: usize,
    /// What this run has to finish as far as known now.
    pub planned: usize,
    /// The study's total, when known.
    pub budget: Option<usize>,
    pub elapsed_s: f64,
    /// Time remaining at this run's rate so far (none before the first).
    pub eta_s: Option<f64>,
    pub last: Option<Evaluation>,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    /// Evaluations in the folder now.
    pub total: usize,
    /// Evaluations this run made.
    pub evaluated: usize,
    /// Of those, how many failed (their error is data in the table).
    pub failed: usize,
    /// The study is finished and its table and summary written.
    pub finished: bool,
    /// Why a shard stopped before the study was finished.
    pub stopped: Option<String>,
    /// The study's summary text (when finished).
    pub summary: Option<String>,
    pub elapsed_s: f64,
}

/// `study.json`: what the folder is a study of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyMeta {
    pub schema: String,
    pub schema_version: u32,
    pub kind: String,
    /// The study's seed (`None` when the runner wrote the file itself).
    pub seed: Option<u64>,
    pub settings: serde_json::Value,
    /// How to rebuild the base run (the command line's spec); null when
    /// the study was run from code.
    #[serde(default)]
    pub base: serde_json::Value,
    pub poolside_version: String,
    pub created: String,
}

impl StudyMeta {
    pub fn new(
        kind: &str,
        seed: Option<u64>,
        settings: serde_json::Value,
        base: serde_json::Value,
    ) -> Self {
        Self {
            schema: STUDY_SCHEMA.into(),
            schema_version: STUDY_SCHEMA_VERSION,
            kind: kind.into(),
            seed,
            settings,
            base,
            poolside_version: env!("CARGO_PKG_VERSION").into(),
            created: chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
        }
    }

    /// Same study (kind, seed, settings, base), whatever the version or time.
    pub fn same_study(&self, other: &StudyMeta) -> bool {
        self.kind == other.kind
            && self.seed == other.seed
            && json_close(&self.settings, &other.settings)
            && json_close(&self.base, &other.base)
    }
}

/// A shard's record, written when it has done its share of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardRecord {
    pub shard: usize,
    pub shards: usize,
    /// The batch's tasks that belong to this shard (done, now or before).
    pub indices: Vec<usize>,
    /// The batch had tasks of other shards, or later batches depend on
    /// this one (an adaptive study): what is left is for `study merge`.
    pub note: String,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StudyError + '_ {
    move |source| StudyError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn store(e: crate::files::StoreError) -> StudyError {
    StudyError::Store(e.to_string())
}

pub fn meta_path(dir: &Path) -> PathBuf {
    dir.join("study.json")
}

pub fn evaluations_dir(dir: &Path) -> PathBuf {
    dir.join("evaluations")
}

pub fn evaluation_path(dir: &Path, index: usize) -> PathBuf {
    evaluations_dir(dir).join(format!("{index:06}.json"))
}

pub fn shards_dir(dir: &Path) -> PathBuf {
    dir.join("shards")
}

/// Reads `study.json`, saying clearly what is wrong with it.
pub fn read_meta(dir: &Path) -> Result<StudyMeta, StudyError> {
    let p = meta_path(dir);
    let text = std::fs::read(&p).map_err(io(&p))?;
    let m: StudyMeta = serde_json::from_slice(&text)
        .map_err(|e| StudyError::Store(format!("{}: not a study description: {e}", p.display())))?;
    if m.schema != STUDY_SCHEMA {
        return Err(StudyError::Store(format!(
            "{}: this is a '{}' file, expected '{STUDY_SCHEMA}'",
            p.display(),
            m.schema
        )));
    }
    if m.schema_version > STUDY_SCHEMA_VERSION {
        return Err(StudyError::Store(format!(
            "{}: schema version {} is newer than this poolside reads ({STUDY_SCHEMA_VERSION}); update poolside",
            p.display(),
            m.schema_version
        )));
    }
    Ok(m)
}

/// Creates the folder and its `study.json`, or checks that an existing
/// one describes the same study (then it is resumed, not overwritten).
pub fn init_study_dir(dir: &Path, meta: &StudyMeta) -> Result<(), StudyError> {
    std::fs::create_dir_all(evaluations_dir(dir)).map_err(io(dir))?;
    let p = meta_path(dir);
    if p.exists() {
        let old = read_meta(dir)?;
        if !old.same_study(meta) {
            return Err(mismatch(dir, &old, meta));
        }
        return Ok(());
    }
    crate::files::write_json_atomic(&p, meta).map_err(store)
}

fn mismatch(dir: &Path, old: &StudyMeta, new: &StudyMeta) -> StudyError {
    let what = if old.kind != new.kind {
        format!("it is a '{}' study, not '{}'", old.kind, new.kind)
    } else if old.seed != new.seed {
        format!("its seed is {:?}, not {:?}", old.seed, new.seed)
    } else if !json_close(&old.base, &new.base) {
        format!("its base run is {}, not {}", old.base, new.base)
    } else {
        format!("its settings are {}, not {}", old.settings, new.settings)
    };
    StudyError::Settings(format!(
        "{} holds another study ({what}): give a new folder, or run it with `poolside study run {}`",
        dir.display(),
        dir.display()
    ))
}

/// Equal JSON, numbers to a relative 1e-12 (a number written and read
/// back may differ in its last bit; settings that differ by design do by
/// far more).
pub fn json_close(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) => close(x, y),
            _ => x == y,
        },
        (V::Array(x), V::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| json_close(a, b))
        }
        (V::Object(x), V::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| json_close(v, w)))
        }
        _ => a == b,
    }
}

fn close(x: f64, y: f64) -> bool {
    x == y || (x - y).abs() <= 1e-12 * x.abs().max(y.abs())
}

/// Every finished evaluation in the folder, sorted by index. A file that
/// does not read as an evaluation is an error naming it: the runner's own
/// writes are atomic, so such a file was damaged by something else, and
/// silently re-running it would hide that (delete it to re-run it).
pub fn load_evaluations(dir: &Path) -> Result<Vec<Evaluation>, StudyError> {
    let ed = evaluations_dir(dir);
    let mut out = Vec::new();
    let rd = match std::fs::read_dir(&ed) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(io(&ed)(e)),
    };
    for entry in rd {
        let entry = entry.map_err(io(&ed))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        // Only NNNNNN.json: a write's temporary file starts with a dot.
        let Some(stem) = name.strip_suffix(".json") else {
            continue;
        };
        if stem.is_empty() || !stem.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let p = entry.path();
        let text = std::fs::read(&p).map_err(io(&p))?;
        let e: Evaluation = serde_json::from_slice(&text).map_err(|err| {
            StudyError::Store(format!(
                "{}: not a readable evaluation ({err}); it was damaged outside poolside — delete it to run that evaluation again",
                p.display()
            ))
        })?;
        if stem.parse::<usize>().ok() != Some(e.index) {
            return Err(StudyError::Store(format!(
                "{}: holds evaluation {}, not {stem}; delete it to run that evaluation again",
                p.display(),
                e.index
            )));
        }
        out.push(e);
    }
    out.sort_by_key(|e| e.index);
    Ok(out)
}

/// Writes one evaluation atomically and returns it as a later read will
/// see it (a number written and read back is what every plan sees).
fn store_evaluation(dir: &Path, e: &Evaluation) -> Result<Evaluation, StudyError> {
    let p = evaluation_path(dir, e.index);
    let text = serde_json::to_vec_pretty(e).map_err(|err| StudyError::Store(err.to_string()))?;
    crate::files::write_atomic(&p, &text).map_err(store)?;
    serde_json::from_slice(&text)
        .map_err(|err| StudyError::Store(format!("{}: {err}", p.display())))
}

/// A stored evaluation must be the planned task: else the folder was made
/// with other settings.
fn check_matches(dir: &Path, stored: &Evaluation, task: &Task) -> Result<(), StudyError> {
    let same_inputs = stored.inputs.len() == task.inputs.len()
        && stored
            .inputs
            .iter()
            .all(|(k, v)| task.inputs.get(k).is_some_and(|w| close(*v, *w)));
    if stored.case == task.case && stored.seed == task.seed && same_inputs {
        return Ok(());
    }
    Err(StudyError::Settings(format!(
        "{}: evaluation {} was made for case '{}', seed {}, inputs {:?}, but these settings plan case '{}', seed {}, inputs {:?}: the folder belongs to other settings — use a new folder",
        evaluation_path(dir, stored.index).display(),
        stored.index,
        stored.case,
        stored.seed,
        stored.inputs,
        task.case,
        task.seed,
        task.inputs
    )))
}

/// Runs (or resumes, or runs one shard of) `study` in `dir`. See the
/// module's documentation for the folder; `progress` is called at the
/// start and after each finished evaluation, on the calling thread.
pub fn run_study(
    study: &dyn Study,
    dir: &Path,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunReport, StudyError> {
    let t0 = Instant::now();
    if let Some((i, n)) = opts.shard
        && (n == 0 || i >= n)
    {
        return Err(StudyError::Settings(format!(
            "shard {i}/{n}: the shard must be 0 to N-1 of N ≥ 1"
        )));
    }
    let meta = StudyMeta::new(
        study.kind(),
        None,
        study.settings_json(),
        serde_json::Value::Null,
    );
    if meta_path(dir).exists() {
        let old = read_meta(dir)?;
        if old.kind != meta.kind || !json_close(&old.settings, &meta.settings) {
            return Err(mismatch(
                dir,
                &old,
                &StudyMeta {
                    seed: old.seed,
                    base: old.base.clone(),
                    ..meta
                },
            ));
        }
        std::fs::create_dir_all(evaluations_dir(dir)).map_err(io(dir))?;
    } else {
        init_study_dir(dir, &meta)?;
    }
    let mine = |index: usize| opts.shard.is_none_or(|(i, n)| index % n == i);
    let mut done = load_evaluations(dir)?;
    let mut report = RunReport::default();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()
        .map_err(|e| StudyError::Settings(format!("no thread pool: {e}")))?;
    let cancelled = || {
        opts.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::SeqCst))
    };
    // Progress counts this run's target: the shard's share, or all.
    let mut counted_done = done.iter().filter(|e| mine(e.index)).count();
    let mut evaluated_here = 0usize;
    loop {
        let tasks = match study.plan(&done) {
            Plan::Finished => break,
            Plan::Evaluate(t) => t,
        };
        let by_index: BTreeMap<usize, &Evaluation> = done.iter().map(|e| (e.index, e)).collect();
        let mut todo = Vec::new();
        for t in &tasks {
            match by_index.get(&t.index) {
                Some(stored) => check_matches(dir, stored, t)?,
                None => todo.push(t.clone()),
            }
        }
        if todo.is_empty() {
            return Err(StudyError::Store(format!(
                "the {} study planned a batch that is already finished (a study bug: it must return Finished)",
                study.kind()
            )));
        }
        let (ours, others): (Vec<Task>, Vec<Task>) = todo.into_iter().partition(|t| mine(t.index));
        let planned = counted_done + ours.len();
        progress(&Progress {
            done: counted_done,
            planned,
            budget: study.budget(),
            elapsed_s: t0.elapsed().as_secs_f64(),
            eta_s: None,
            last: None,
        });
        let finished = run_batch(study, dir, &pool, &ours, &cancelled, |e| {
            counted_done += 1;
            evaluated_here += 1;
            let elapsed_s = t0.elapsed().as_secs_f64();
            let rate = evaluated_here as f64 / elapsed_s.max(1e-9);
            progress(&Progress {
                done: counted_done,
                planned,
                budget: study.budget(),
                elapsed_s,
                eta_s: Some(planned.saturating_sub(counted_done) as f64 / rate),
                last: Some(e.clone()),
            });
        })?;
        report.evaluated += finished.len();
        report.failed += finished.iter().filter(|e| e.error.is_some()).count();
        done.extend(finished);
        done.sort_by_key(|e| e.index);
        if ours.iter().any(|t| by_index_missing(&done, t.index)) {
            return Err(StudyError::Interrupted {
                done: done.len(),
                planned: study
                    .budget()
                    .unwrap_or(done.len() + others.len() + ours.len()),
            });
        }
        if let Some((i, n)) = opts.shard
            && !others.is_empty()
        {
            // The rest of this batch is other shards'; a later batch of an
            // adaptive study depends on all of this one, so it is merge's.
            let note = format!(
                "shard {i}/{n} did its {} of this batch's {} evaluations; the other shards do the rest, then `poolside study merge` gathers them{}",
                ours.len(),
                ours.len() + others.len(),
                if study.budget().is_some_and(|b| b > tasks.len()) {
                    " and runs any later (adaptive) stages locally: only a study's first batch can be sharded"
                } else {
                    ""
                }
            );
            // Its share of everything so far: what merge checks is there.
            let all: BTreeSet<usize> = done
                .iter()
                .map(|e| e.index)
                .chain(tasks.iter().map(|t| t.index))
                .collect();
            write_shard_record(dir, i, n, &all, &note)?;
            report.stopped = Some(note);
            report.total = done.len();
            report.elapsed_s = t0.elapsed().as_secs_f64();
            return Ok(report);
        }
    }
    report.total = done.len();
    if let Some((i, n)) = opts.shard {
        // A shard that finds the study finished leaves the table to merge
        // (shards write at the same time; merge writes once).
        let note = format!(
            "shard {i}/{n}: the study is finished; `poolside study merge` writes its table"
        );
        let all: BTreeSet<usize> = done.iter().map(|e| e.index).collect();
        write_shard_record(dir, i, n, &all, &note)?;
        report.stopped = Some(note);
    } else {
        write_tables(dir, &done)?;
        report.summary = Some(study.summarise(&done, dir)?);
        report.finished = true;
    }
    report.elapsed_s = t0.elapsed().as_secs_f64();
    Ok(report)
}

fn by_index_missing(done: &[Evaluation], index: usize) -> bool {
    done.binary_search_by_key(&index, |e| e.index).is_err()
}

fn write_shard_record(
    dir: &Path,
    i: usize,
    n: usize,
    indices: &BTreeSet<usize>,
    note: &str,
) -> Result<(), StudyError> {
    let sd = shards_dir(dir);
    std::fs::create_dir_all(&sd).map_err(io(&sd))?;
    let rec = ShardRecord {
        shard: i,
        shards: n,
        indices: indices.iter().copied().filter(|k| k % n == i).collect(),
        note: note.into(),
    };
    crate::files::write_json_atomic(&sd.join(format!("{i}-of-{n}.json")), &rec).map_err(store)
}

/// The shards' records in the folder.
pub fn read_shard_records(dir: &Path) -> Result<Vec<ShardRecord>, StudyError> {
    let sd = shards_dir(dir);
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(&sd) else {
        return Ok(out);
    };
    for entry in rd {
        let p = entry.map_err(io(&sd))?.path();
        if p.extension().is_some_and(|x| x == "json")
            && !p
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        {
            let text = std::fs::read(&p).map_err(io(&p))?;
            out.push(serde_json::from_slice(&text).map_err(|e| {
                StudyError::Store(format!("{}: not a shard record: {e}", p.display()))
            })?);
        }
    }
    out.sort_by_key(|r: &ShardRecord| (r.shards, r.shard));
    Ok(out)
}

/// What `study merge` must check before it gathers: the shards that have
/// not reported, and the evaluations of reported shards that are missing.
/// Empty when every shard finished its share (or there were no shards).
pub fn missing_shards(dir: &Path) -> Result<Vec<String>, StudyError> {
    let recs = read_shard_records(dir)?;
    let Some(n) = recs.iter().map(|r| r.shards).max() else {
        return Ok(Vec::new());
    };
    let done: BTreeSet<usize> = load_evaluations(dir)?.iter().map(|e| e.index).collect();
    let mut out = Vec::new();
    for i in 0..n {
        match recs.iter().find(|r| r.shard == i && r.shards == n) {
            None => out.push(format!(
                "shard {i}/{n} has not finished (no shards/{i}-of-{n}.json): run `poolside study run --shard {i}/{n} {}` again",
                dir.display()
            )),
            Some(r) => {
                let lost: Vec<usize> = r.indices.iter().copied().filter(|k| !done.contains(k)).collect();
                if !lost.is_empty() {
                    out.push(format!("shard {i}/{n} reported evaluations {lost:?} that are not in evaluations/"));
                }
            }
        }
    }
    Ok(out)
}

/// Runs `tasks` on `pool`, writing each as it finishes and passing it to
/// `on_done` on this thread; stops starting new ones once `cancelled`.
/// Returns the finished evaluations as read back.
fn run_batch(
    study: &dyn Study,
    dir: &Path,
    pool: &rayon::ThreadPool,
    tasks: &[Task],
    cancelled: &(dyn Fn() -> bool + Sync),
    mut on_done: impl FnMut(&Evaluation),
) -> Result<Vec<Evaluation>, StudyError> {
    let (tx, rx) = crossbeam_channel::unbounded::<Evaluation>();
    let failure: Mutex<Option<StudyError>> = Mutex::new(None);
    let stop = AtomicBool::new(false);
    let mut finished = Vec::with_capacity(tasks.len());
    std::thread::scope(|s| {
        let (failure, stop) = (&failure, &stop);
        s.spawn(move || {
            pool.install(|| {
                tasks.par_iter().for_each_with(tx, |tx, t| {
                    if stop.load(Ordering::SeqCst) || cancelled() {
                        return;
                    }
                    let e = study.evaluate(t);
                    match store_evaluation(dir, &e) {
                        Ok(back) => {
                            let _ = tx.send(back);
                        }
                        Err(err) => {
                            stop.store(true, Ordering::SeqCst);
                            failure
                                .lock()
                                .unwrap_or_else(|p| p.into_inner())
                                .get_or_insert(err);
                        }
                    }
                });
            });
        });
        // The sender went into the pool: the channel closes when it ends.
        for e in rx.iter() {
            on_done(&e);
            finished.push(e);
        }
    });
    if let Some(err) = failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(err);
    }
    Ok(finished)
}

/// `evaluations.csv` and `evaluations.jsonl` from `done` (sorted).
pub fn write_tables(dir: &Path, done: &[Evaluation]) -> Result<(), StudyError> {
    crate::files::write_atomic(
        &dir.join("evaluations.csv"),
        evaluations_csv(done).as_bytes(),
    )
    .map_err(store)?;
    let mut jsonl = String::new();
    for e in done {
        jsonl
            .push_str(&serde_json::to_string(e).map_err(|err| StudyError::Store(err.to_string()))?);
        jsonl.push('\n');
    }
    crate::files::write_atomic(&dir.join("evaluations.jsonl"), jsonl.as_bytes()).map_err(store)
}

/// The table: index, case, seed, every input, every output (the union of
/// the keys, sorted; an output named like an input is `output:NAME`),
/// verdict, error. Empty cells where a key is absent. No wall times (see
/// the module's documentation).
pub fn evaluations_csv(done: &[Evaluation]) -> String {
    let inputs: BTreeSet<&str> = done
        .iter()
        .flat_map(|e| e.inputs.keys().map(String::as_str))
        .collect();
    let outputs: BTreeSet<&str> = done
        .iter()
        .flat_map(|e| e.outputs.keys().map(String::as_str))
        .filter(|k| !TIMING_OUTPUTS.contains(k))
        .collect();
    let mut head: Vec<String> = vec!["index".into(), "case".into(), "seed".into()];
    head.extend(inputs.iter().map(|k| k.to_string()));
    head.extend(outputs.iter().map(|k| {
        if inputs.contains(k) {
            format!("output:{k}")
        } else {
            k.to_string()
        }
    }));
    head.extend(["verdict".into(), "error".into()]);
    let mut s = head
        .iter()
        .map(|h| csv_cell(h))
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    let num = |v: Option<&f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    for e in done {
        let mut row = vec![e.index.to_string(), csv_cell(&e.case), e.seed.to_string()];
        row.extend(inputs.iter().map(|k| num(e.inputs.get(*k))));
        row.extend(outputs.iter().map(|k| num(e.outputs.get(*k))));
        row.push(csv_cell(&e.verdict));
        row.push(csv_cell(e.error.as_deref().unwrap_or("")));
        s.push_str(&row.join(","));
        s.push('\n');
    }
    s
}

fn csv_cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_takes_the_union_of_keys_and_quotes_text() {
        let mut a = Evaluation {
            index: 0,
            case: "a,b".into(),
            seed: 3,
            ..Default::default()
        };
        a.inputs.insert("k".into(), 1.5);
        a.outputs.insert("x".into(), 2.0);
        a.outputs.insert("solve_seconds".into(), 0.1);
        let mut b = a.clone();
        b.index = 1;
        b.case = "c".into();
        b.outputs.clear();
        b.outputs.insert("k".into(), 7.0);
        b.error = Some("said \"no\"".into());
        let csv = evaluations_csv(&[a, b]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "index,case,seed,k,output:k,x,verdict,error");
        assert_eq!(lines[1], "0,\"a,b\",3,1.5,,2,,");
        assert_eq!(lines[2], "1,c,3,1.5,7,,,\"said \"\"no\"\"\"");
    }

    #[test]
    fn json_close_tolerates_the_last_bit_only() {
        let a = serde_json::json!({"g": [1.0, 0.1 + 0.2], "n": "x"});
        let b = serde_json::json!({"g": [1.0, 0.3], "n": "x"});
        assert!(json_close(&a, &b));
        let c = serde_json::json!({"g": [1.0, 0.3001], "n": "x"});
        assert!(!json_close(&a, &c));
        assert!(!json_close(&a, &serde_json::json!({"g": [1.0, 0.3]})));
    }
}
