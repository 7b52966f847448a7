//! `poolside study …`: a study folder made, run (here, with a progress bar,
//! interruptible with Ctrl-C and resumable), or written out as a Slurm
//! array job; `study run` resumes a folder or runs one shard of it,
//! `study merge` gathers the shards, `study status` says where it stands.
//! The machinery is `crate::study::runner`; see docs/studies-cluster.md.

use crate::study::Study;
use crate::study::registry::{self, BaseSpec};
use crate::study::runner::{self, Progress, RunOptions, RunReport};
use crate::study::slurm::{SlurmSettings, write_scripts};
use crate::study::sweep::SweepArgs;
use clap::{Args, Subcommand};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct StudyArgs {
    #[command(subcommand)]
    pub command: StudyCommand,
}

#[derive(Subcommand, Debug)]
pub enum StudyCommand {
    /// Re-solve the base run over a grid of solve settings (the cartesian
    /// product of --strength-scale, --cutoff-per-kick, --rho).
    Sweep {
        #[command(flatten)]
        new: NewStudyArgs,
        #[command(flatten)]
        args: SweepArgs,
    },
    /// Kinematic tuning (thesis ch. 5, eq. 5.1): the run's joint angles as
    /// Fourier series, their amplitudes scaled by k, the speed iterated
    /// against an equivalent drag until it settles.
    Tuning {
        #[command(flatten)]
        new: NewStudyArgs,
        #[command(flatten)]
        args: crate::study::tuning::TuningArgs,
    },
    /// Digitisation-error Monte Carlo (thesis ch. 6): normal errors on each
    /// node alone and on all together, through the whole chain.
    Montecarlo {
        #[command(flatten)]
        new: NewStudyArgs,
        #[command(flatten)]
        args: crate::study::montecarlo::MonteCarloArgs,
    },
    /// Surrogate multi-objective optimisation (thesis ch. 7): Fourier
    /// coefficients of chosen joints, Kriging + expected hypervolume
    /// improvement, and NSGA-II on the model itself.
    Optimise {
        #[command(flatten)]
        new: NewStudyArgs,
        #[command(flatten)]
        args: crate::study::optimise::OptimiseArgs,
    },
    /// The headline figures' uncertainty: the solve repeated with tracking,
    /// pixel scale and tow-line speed perturbed (what `poolside solve
    /// --uncertainty N` adds to results.json, as a study of its own).
    Uncertainty {
        #[command(flatten)]
        new: NewStudyArgs,
        #[command(flatten)]
        args: crate::study::uncertainty::UncertaintyArgs,
    },
    /// Resume a study folder, or run one shard of it (an array task).
    Run {
        dir: PathBuf,
        /// `i/N`: only the evaluations whose index % N is i (0-based).
        #[arg(long, value_parser = parse_shard)]
        shard: Option<(usize, usize)>,
        /// Threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Gather a sharded study: check every shard's evaluations, run any
    /// later (adaptive) stages here, write the table and the summary.
    Merge {
        dir: PathBuf,
        #[arg(long)]
        threads: Option<usize>,
        /// Run the evaluations of shards that did not finish here instead
        /// of refusing.
        #[arg(long)]
        run_missing: bool,
    },
    /// Where a study folder stands.
    Status { dir: PathBuf },
}

/// What every new study takes: its folder, its base run, seed, threads,
/// and whether to run here or write a Slurm array job.
#[derive(Args, Debug, Clone)]
pub struct NewStudyArgs {
    /// The study folder (created; an existing one of the same study is
    /// resumed).
    #[arg(long)]
    pub out: PathBuf,
    /// The base run: a recorded run folder (its video tracked).
    #[arg(
        long,
        conflicts_with = "virtual_swimmer",
        required_unless_present = "virtual_swimmer"
    )]
    pub run: Option<PathBuf>,
    /// The base run: the virtual swimmer's true kinematics, t1 or t2.
    #[arg(long = "virtual", value_name = "TECHNIQUE")]
    pub virtual_swimmer: Option<crate::demo::Technique>,
    /// Kicks of the virtual swimmer's run.
    #[arg(long, default_value_t = 10, requires = "virtual_swimmer")]
    pub kicks: usize,
    /// How the virtual swimmer moves: forward (the demo's swimmer, its
    /// body driven by the joints in water) or prescribed (the kinematic
    /// benchmark swimmer: the preset's toe amplitude at the preset speed,
    /// St ≈ 0.96, which the solver itself grades invalid).
    #[arg(long, default_value = "forward", value_parser = ["forward", "prescribed"], requires = "virtual_swimmer")]
    pub dynamics: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write a Slurm array job (DIR/slurm/) instead of running here.
    #[arg(long)]
    pub slurm: bool,
    /// Array tasks (shards) with --slurm.
    #[arg(long, default_value_t = 4, requires = "slurm")]
    pub shards: usize,
    /// Cores per array task with --slurm.
    #[arg(long, default_value_t = 4, requires = "slurm")]
    pub cpus_per_task: usize,
    /// Slurm partition.
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// Wall-time limit per array task, HH:MM:SS.
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// The poolside the array tasks run (default: this one's absolute path).
    #[arg(long, requires = "slurm")]
    pub binary: Option<PathBuf>,
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("shard '{s}': give i/N, e.g. 0/4"))?;
    let (i, n): (usize, usize) = (
        i.trim()
            .parse()
            .map_err(|_| format!("shard '{s}': i is not a number"))?,
        n.trim()
            .parse()
            .map_err(|_| format!("shard '{s}': N is not a number"))?,
    );
    if n == 0 || i >= n {
        return Err(format!("shard '{s}': i must be 0 to N-1"));
    }
    Ok((i, n))
}

/// The base run the options name.
fn base_spec_of(a: &NewStudyArgs) -> Result<BaseSpec, String> {
    match (&a.run, a.virtual_swimmer) {
        (Some(dir), _) => Ok(BaseSpec::Run {
            dir: std::path::absolute(dir).map_err(|e| format!("{}: {e}", dir.display()))?,
        }),
        (None, Some(t)) => {
            if a.kicks == 0 {
                return Err("--kicks must be at least 1".into());
            }
            Ok(BaseSpec::Virtual {
                technique: t.to_string(),
                kicks: a.kicks,
                dynamics: a.dynamics.clone(),
            })
        }
        (None, None) => Err("give the base run: --run RUN_DIR or --virtual t1|t2".into()),
    }
}

/// Runs a `poolside study …` command.
pub fn run(a: &StudyArgs) -> Result<(), String> {
    match &a.command {
        StudyCommand::Sweep { new, args } => new_study("sweep", new, args.settings_json()),
        StudyCommand::Tuning { new, args } => new_study("tuning", new, args.settings()),
        StudyCommand::Montecarlo { new, args } => new_study("montecarlo", new, args.settings()),
        StudyCommand::Optimise { new, args } => new_study("optimise", new, args.settings()),
        StudyCommand::Uncertainty { new, args } => new_study("uncertainty", new, args.settings()),
        StudyCommand::Run {
            dir,
            shard,
            threads,
        } => {
            let study = open(dir)?;
            let report = run_here(study.as_ref(), dir, *shard, *threads)?;
            print_report(dir, &report);
            Ok(())
        }
        StudyCommand::Merge {
            dir,
            threads,
            run_missing,
        } => merge(dir, *threads, *run_missing),
        StudyCommand::Status { dir } => status(dir),
    }
}

/// A new study (or the same one resumed): folder, base, then run or
/// write the Slurm job.
pub fn new_study(kind: &str, a: &NewStudyArgs, settings: serde_json::Value) -> Result<(), String> {
    let spec = base_spec_of(a)?;
    let dir = std::path::absolute(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    eprintln!("solving the base run …");
    let study = registry::create(kind, settings, &spec, a.seed, &dir)?;
    if a.slurm {
        let binary = match &a.binary {
            Some(b) => std::path::absolute(b).map_err(|e| format!("{}: {e}", b.display()))?,
            None => {
                std::env::current_exe().map_err(|e| format!("the path of this poolside: {e}"))?
            }
        };
        let w = write_scripts(
            &dir,
            &SlurmSettings {
                shards: a.shards,
                cpus_per_task: a.cpus_per_task,
                time: a.time.clone(),
                partition: a.partition.clone(),
                binary,
                job_name: format!("poolside-{kind}"),
            },
        )
        .map_err(|e| e.to_string())?;
        println!(
            "wrote {} and {}; submit with\n\n{}\n(or: bash {})",
            w.study.display(),
            w.merge.display(),
            w.commands,
            w.submit.display()
        );
        if study.budget().is_some_and(|b| b > 0) && kind != "sweep" {
            println!(
                "note: only a study's first batch is sharded; an adaptive study's later stages run in the merge job"
            );
        }
        return Ok(());
    }
    let report = run_here(study.as_ref(), &dir, None, a.threads)?;
    print_report(&dir, &report);
    Ok(())
}

/// Reads `study.json` and rebuilds its study on its base run.
fn open(dir: &Path) -> Result<Box<dyn Study>, String> {
    eprintln!("solving the base run …");
    registry::open(dir).map(|(study, _)| study)
}

fn merge(dir: &Path, threads: Option<usize>, run_missing: bool) -> Result<(), String> {
    let missing = runner::missing_shards(dir).map_err(|e| e.to_string())?;
    if !missing.is_empty() {
        if run_missing {
            eprintln!(
                "{}\n… running them here (--run-missing)",
                missing.join("\n")
            );
        } else {
            return Err(format!(
                "{}\n(or `poolside study merge --run-missing {}` to run them here)",
                missing.join("\n"),
                dir.display()
            ));
        }
    }
    let study = open(dir)?;
    let report = run_here(study.as_ref(), dir, None, threads)?;
    print_report(dir, &report);
    Ok(())
}

fn status(dir: &Path) -> Result<(), String> {
    let meta = runner::read_meta(dir).map_err(|e| e.to_string())?;
    let done = runner::load_evaluations(dir).map_err(|e| e.to_string())?;
    let failed = done.iter().filter(|e| e.error.is_some()).count();
    println!(
        "{}: {} study, seed {:?}, made {} by poolside {}",
        dir.display(),
        meta.kind,
        meta.seed,
        meta.created,
        meta.poolside_version
    );
    println!("settings: {}", meta.settings);
    println!("base run: {}", meta.base);
    println!("evaluations: {} finished ({failed} failed)", done.len());
    for r in runner::read_shard_records(dir).map_err(|e| e.to_string())? {
        println!(
            "shard {}/{}: {} evaluations — {}",
            r.shard,
            r.shards,
            r.indices.len(),
            r.note
        );
    }
    for m in runner::missing_shards(dir).map_err(|e| e.to_string())? {
        println!("{m}");
    }
    let csv = dir.join("evaluations.csv");
    if csv.exists() {
        println!("finished: {} and summary written", csv.display());
    } else {
        println!(
            "not finished: `poolside study run {}` resumes it",
            dir.display()
        );
    }
    Ok(())
}

/// Set by SIGINT/SIGTERM (Ctrl-C, or Slurm's time limit); a thread copies
/// it into the runner's cancel flag.
static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(sig: libc::c_int) {
    SIGNALLED.store(true, Ordering::SeqCst);
    // A second Ctrl-C ends the process at once.
    unsafe {
        libc::signal(sig, libc::SIG_DFL);
    }
}

/// The cancel flag, raised by Ctrl-C or SIGTERM.
fn cancel_on_signals() -> Arc<AtomicBool> {
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: the handler only stores an atomic and resets itself, both
    // async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    std::thread::spawn(move || {
        loop {
            if SIGNALLED.load(Ordering::SeqCst) {
                f.store(true, Ordering::SeqCst);
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    });
    flag
}

fn run_here(
    study: &dyn Study,
    dir: &Path,
    shard: Option<(usize, usize)>,
    threads: Option<usize>,
) -> Result<RunReport, String> {
    let opts = RunOptions {
        shard,
        threads,
        cancel: Some(cancel_on_signals()),
    };
    let mut bar = Bar::new();
    let r = runner::run_study(study, dir, &opts, &mut |p| bar.show(p));
    bar.end();
    r.map_err(|e| e.to_string())
}

fn print_report(dir: &Path, r: &RunReport) {
    println!(
        "{}: {} evaluations here ({} failed) in {:.1} s; {} in the folder",
        dir.display(),
        r.evaluated,
        r.failed,
        r.elapsed_s,
        r.total
    );
    if let Some(s) = &r.stopped {
        println!("{s}");
    }
    if r.finished {
        println!(
            "finished: {}, {}, {}",
            dir.join("evaluations.csv").display(),
            dir.join("evaluations.jsonl").display(),
            dir.join("summary.md").display()
        );
    }
}

/// The one-line progress bar on stderr: `\r`-redrawn at most 10 times a
/// second on a terminal, a plain line every 10 s into a log (a Slurm
/// task's output file).
struct Bar {
    last: Option<Instant>,
    tty: bool,
    drawn: bool,
}

impl Bar {
    fn new() -> Self {
        Self {
            last: None,
            tty: std::io::stderr().is_terminal(),
            drawn: false,
        }
    }

    fn show(&mut self, p: &Progress) {
        let every = if self.tty {
            Duration::from_millis(100)
        } else {
            Duration::from_secs(10)
        };
        let end = p.done >= p.planned;
        if self.last.is_some_and(|t| t.elapsed() < every) && !end {
            return;
        }
        self.last = Some(Instant::now());
        let line = bar_line(p);
        let mut e = std::io::stderr().lock();
        if self.tty {
            let _ = write!(e, "\r{line}\x1b[K");
            self.drawn = true;
        } else {
            let _ = writeln!(e, "{line}");
        }
        let _ = e.flush();
    }

    fn end(&mut self) {
        if self.drawn {
            eprintln!();
        }
    }
}

/// `[#######.......]  12/48  3.1 eval/s  1:02 elapsed  0:11 left`
pub fn bar_line(p: &Progress) -> String {
    const W: usize = 30;
    let total = p.planned.max(1);
    let fill = (p.done * W / total).min(W);
    let rate = if p.elapsed_s > 0.0 && p.done > 0 {
        p.done as f64 / p.elapsed_s
    } else {
        0.0
    };
    let left = p.eta_s.map(clock).unwrap_or_else(|| "–".into());
    let budget = match p.budget {
        Some(b) if b != p.planned => format!(" (study {b})"),
        _ => String::new(),
    };
    format!(
        "[{}{}] {}/{}{budget}  {:.2} eval/s  {} elapsed  {} left",
        "#".repeat(fill),
        ".".repeat(W - fill),
        p.done,
        p.planned,
        rate,
        clock(p.elapsed_s),
        left
    )
}

fn clock(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_bars_read() {
        assert_eq!(parse_shard("2/4"), Ok((2, 4)));
        assert!(parse_shard("4/4").is_err());
        assert!(parse_shard("1").is_err());
        let p = Progress {
            done: 5,
            planned: 10,
            budget: Some(10),
            elapsed_s: 2.0,
            eta_s: Some(65.0),
            last: None,
        };
        let l = bar_line(&p);
        assert!(
            l.starts_with(&format!("[{}{}] 5/10 ", "#".repeat(15), ".".repeat(15))),
            "{l}"
        );
        assert!(l.contains("2.50 eval/s") && l.contains("1:05 left"), "{l}");
        let spec = BaseSpec::Virtual {
            technique: "t1".into(),
            kicks: 3,
            dynamics: "forward".into(),
        };
        let j = serde_json::to_value(&spec).unwrap();
        assert_eq!(j["source"], "virtual");
        assert_eq!(serde_json::from_value::<BaseSpec>(j).unwrap(), spec);
        // A folder from before `dynamics` was saved is of the kinematic swimmer.
        let old: BaseSpec = serde_json::from_value(
            serde_json::json!({"source": "virtual", "technique": "t1", "kicks": 3}),
        )
        .unwrap();
        assert!(matches!(old, BaseSpec::Virtual { dynamics, .. } if dynamics == "prescribed"));
    }
}
