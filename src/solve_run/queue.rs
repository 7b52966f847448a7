//! The background solver queue: named worker threads take jobs (a run
//! folder and settings) from a bounded channel, report progress and results
//! as events, and stop early when a job is cancelled. The UI and the
//! recorder submit a job after every run and stay responsive meanwhile.

use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;

/// One piece of work.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    pub id: u64,
    pub run_dir: PathBuf,
    /// Results of a labelled solve are kept beside the default ones.
    pub label: Option<String>,
    pub settings: serde_json::Value,
}

#[derive(Debug, Clone, PartialEq)]
pub enum SolverEvent {
    Started {
        job: u64,
    },
    /// `fraction` from 0 to 1, with the stage's name.
    Progress {
        job: u64,
        fraction: f64,
        stage: String,
    },
    Finished {
        job: u64,
        summary: String,
        results: PathBuf,
    },
    Failed {
        job: u64,
        message: String,
    },
    Cancelled {
        job: u64,
    },
    /// A job announced finished ([`JobContext::announce`]) rewrote its
    /// results afterwards (e.g. added their uncertainty): read them again.
    Updated {
        job: u64,
        results: PathBuf,
    },
}

/// What a job function gets: progress reporting and the cancel flag.
pub struct JobContext<'a> {
    job: &'a Job,
    events: &'a Sender<SolverEvent>,
    cancel: &'a AtomicBool,
    /// The queue's waiting jobs.
    jobs: &'a Receiver<(Job, Arc<AtomicBool>)>,
    /// Set when the queue is dropped: nobody reads the events any more.
    closed: &'a AtomicBool,
    /// The job's results were announced ([`announce`](Self::announce)).
    announced: AtomicBool,
}

impl JobContext<'_> {
    /// Progress of a job not yet announced finished (after that the
    /// screens show its results, so progress is not sent).
    pub fn progress(&self, fraction: f64, stage: &str) {
        if self.announced.load(Ordering::SeqCst) {
            return;
        }
        let _ = self.events.try_send(SolverEvent::Progress {
            job: self.job.id,
            fraction: fraction.clamp(0.0, 1.0),
            stage: stage.to_string(),
        });
    }

    /// Long stages check this between steps and return early.
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::SeqCst)
    }

    /// The queue was dropped (its owner is gone, e.g. a closed app or a
    /// finished test): follow-up work that only adds to shown results
    /// stops.
    pub fn abandoned(&self) -> bool {
        self.closed.load(Ordering::SeqCst)
    }

    /// Jobs waiting behind this one (follow-up work gives way to them).
    pub fn waiting(&self) -> usize {
        self.jobs.len()
    }

    /// Sends the job's `Finished` now, before its follow-up work (which
    /// may rewrite the results): the screens show the results at once; the
    /// job's end then sends [`SolverEvent::Updated`] instead of a second
    /// final event (a failure or cancel of the follow-up sends nothing: the
    /// announced results stand).
    pub fn announce(&self, summary: String, results: PathBuf) {
        if !self.announced.swap(true, Ordering::SeqCst) {
            let _ = self.events.send(SolverEvent::Finished {
                job: self.job.id,
                summary,
                results,
            });
        }
    }
}

/// The outcome of a job function.
pub enum JobOutcome {
    Done { summary: String, results: PathBuf },
    Cancelled,
}

/// The cancel flags of queued and running jobs.
type CancelFlags = Arc<std::sync::Mutex<Vec<(u64, Arc<AtomicBool>)>>>;

pub type JobFn = dyn Fn(&Job, &JobContext) -> Result<JobOutcome, String> + Send + Sync;

pub struct SolverQueue {
    jobs: Sender<(Job, Arc<AtomicBool>)>,
    events: Receiver<SolverEvent>,
    cancels: CancelFlags,
    next_id: AtomicU64,
    workers: Vec<JoinHandle<()>>,
    /// Held for its drop: tells running jobs that nobody listens.
    _closed: ClosedOnDrop,
}

/// Raises its flag when dropped (with the queue that owns it).
struct ClosedOnDrop(Arc<AtomicBool>);

impl Drop for ClosedOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

/// One job on a worker: its events, from `Started` to its last one.
fn run_job(
    job: &Job,
    cancel: &AtomicBool,
    f: &JobFn,
    tx: &Sender<SolverEvent>,
    waiting: &Receiver<(Job, Arc<AtomicBool>)>,
    closed: &AtomicBool,
) {
    let id = job.id;
    let send = |e| {
        let _ = tx.send(e);
    };
    if cancel.load(Ordering::SeqCst) {
        return send(SolverEvent::Cancelled { job: id });
    }
    send(SolverEvent::Started { job: id });
    let ctx = JobContext {
        job,
        events: tx,
        cancel,
        jobs: waiting,
        closed,
        announced: AtomicBool::new(false),
    };
    // A panic in a solver must not take the queue down.
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(job, &ctx)));
    if ctx.announced.load(Ordering::SeqCst) {
        // `Finished` went out already: only a rewrite of the results is news.
        if let Ok(Ok(JobOutcome::Done { results, .. })) = out {
            send(SolverEvent::Updated { job: id, results });
        }
        return;
    }
    send(match out {
        Ok(Ok(JobOutcome::Done { summary, results })) => SolverEvent::Finished {
            job: id,
            summary,
            results,
        },
        Ok(Ok(JobOutcome::Cancelled)) => SolverEvent::Cancelled { job: id },
        Ok(Err(message)) => SolverEvent::Failed { job: id, message },
        Err(_) => SolverEvent::Failed {
            job: id,
            message: "the solver stopped unexpectedly (internal error)".into(),
        },
    });
}

impl SolverQueue {
    pub fn new(workers: usize, capacity: usize, f: Arc<JobFn>) -> Self {
        Self::with_waker(workers, capacity, f, None)
    }

    /// As [`new`](Self::new), and `waker` is called after each job's last
    /// event (finished, failed or cancelled), e.g. to repaint a UI that
    /// otherwise sleeps until input.
    pub fn with_waker(
        workers: usize,
        capacity: usize,
        f: Arc<JobFn>,
        waker: Option<Arc<dyn Fn() + Send + Sync>>,
    ) -> Self {
        let (job_tx, job_rx) = bounded::<(Job, Arc<AtomicBool>)>(capacity.max(1));
        let (ev_tx, ev_rx) = bounded(1024);
        let cancels: CancelFlags = Arc::new(std::sync::Mutex::new(Vec::new()));
        let closed = Arc::new(AtomicBool::new(false));
        let workers = (0..workers.max(1))
            .filter_map(|i| {
                let (rx, tx, f) = (job_rx.clone(), ev_tx.clone(), f.clone());
                let (cancels, waker, closed) = (cancels.clone(), waker.clone(), closed.clone());
                std::thread::Builder::new()
                    .name(format!("solver-{i}"))
                    .spawn(move || {
                        for (job, cancel) in rx.iter() {
                            run_job(&job, &cancel, &*f, &tx, &rx, &closed);
                            if let Ok(mut c) = cancels.lock() {
                                c.retain(|(j, _)| *j != job.id);
                            }
                            if let Some(w) = &waker {
                                w();
                            }
                        }
                    })
                    .ok()
            })
            .collect();
        Self {
            jobs: job_tx,
            events: ev_rx,
            cancels,
            next_id: AtomicU64::new(1),
            workers,
            _closed: ClosedOnDrop(closed),
        }
    }

    /// Queues a job; refuses (rather than blocks) when the queue is full.
    pub fn submit(
        &self,
        run_dir: PathBuf,
        label: Option<String>,
        settings: serde_json::Value,
    ) -> Result<u64, String> {
        let id = self.next_id.fetch_add(1, Ordering::SeqCst);
        let cancel = Arc::new(AtomicBool::new(false));
        if let Ok(mut c) = self.cancels.lock() {
            c.push((id, cancel.clone()));
        }
        let job = Job {
            id,
            run_dir,
            label,
            settings,
        };
        match self.jobs.try_send((job, cancel)) {
            Ok(()) => Ok(id),
            Err(TrySendError::Full(_)) => {
                Err("the solver queue is full; wait for a run to finish".into())
            }
            Err(TrySendError::Disconnected(_)) => Err("the solver has stopped".into()),
        }
    }

    pub fn cancel(&self, job: u64) {
        if let Ok(c) = self.cancels.lock() {
            for (j, flag) in c.iter() {
                if *j == job {
                    flag.store(true, Ordering::SeqCst);
                }
            }
        }
    }

    pub fn events(&self) -> &Receiver<SolverEvent> {
        &self.events
    }

    /// Finishes queued jobs and joins the workers.
    pub fn shutdown(self) {
        let Self { jobs, workers, .. } = self;
        drop(jobs);
        for w in workers {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn slow_job() -> Arc<JobFn> {
        Arc::new(|job: &Job, ctx: &JobContext| {
            if job.settings["fail"].as_bool() == Some(true) {
                return Err("bad settings".into());
            }
            if job.settings["panic"].as_bool() == Some(true) {
                panic!("solver bug");
            }
            for i in 0..50 {
                if ctx.cancelled() {
                    return Ok(JobOutcome::Cancelled);
                }
                ctx.progress(i as f64 / 50.0, "working");
                std::thread::sleep(Duration::from_millis(2));
            }
            Ok(JobOutcome::Done {
                summary: format!("done {}", job.run_dir.display()),
                results: job.run_dir.join("results.json"),
            })
        })
    }

    fn collect(q: &SolverQueue, want_final: usize) -> Vec<SolverEvent> {
        let mut out = Vec::new();
        let mut finals = 0;
        while finals < want_final {
            let e = q
                .events()
                .recv_timeout(Duration::from_secs(10))
                .expect("an event");
            if matches!(
                e,
                SolverEvent::Finished { .. }
                    | SolverEvent::Failed { .. }
                    | SolverEvent::Cancelled { .. }
            ) {
                finals += 1;
            }
            out.push(e);
        }
        out
    }

    #[test]
    fn jobs_finish_fail_and_cancel_as_events() {
        let q = SolverQueue::new(2, 8, slow_job());
        let a = q
            .submit("/runs/a".into(), None, serde_json::json!({}))
            .unwrap();
        let b = q
            .submit("/runs/b".into(), None, serde_json::json!({"fail": true}))
            .unwrap();
        let c = q
            .submit(
                "/runs/c".into(),
                Some("strong".into()),
                serde_json::json!({}),
            )
            .unwrap();
        let d = q
            .submit("/runs/d".into(), None, serde_json::json!({"panic": true}))
            .unwrap();
        q.cancel(c);
        let ev = collect(&q, 4);
        let final_of = |id| {
            ev.iter()
                .rev()
                .find(|e| match e {
                    SolverEvent::Finished { job, .. }
                    | SolverEvent::Failed { job, .. }
                    | SolverEvent::Cancelled { job } => *job == id,
                    _ => false,
                })
                .cloned()
                .unwrap()
        };
        assert!(matches!(final_of(a), SolverEvent::Finished { .. }));
        assert!(
            matches!(final_of(b), SolverEvent::Failed { ref message, .. } if message == "bad settings")
        );
        assert!(matches!(final_of(c), SolverEvent::Cancelled { .. }));
        assert!(
            matches!(final_of(d), SolverEvent::Failed { ref message, .. } if message.contains("internal error"))
        );
        assert!(
            ev.iter()
                .any(|e| matches!(e, SolverEvent::Progress { job, .. } if *job == a))
        );
        q.shutdown();
    }

    #[test]
    fn a_full_queue_refuses_instead_of_blocking() {
        let q = SolverQueue::new(1, 1, slow_job());
        let mut refused = false;
        for i in 0..10 {
            if q.submit(format!("/runs/{i}").into(), None, serde_json::json!({}))
                .is_err()
            {
                refused = true;
            }
        }
        assert!(refused);
        q.shutdown();
    }
}
