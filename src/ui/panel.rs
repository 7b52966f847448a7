//! What a panel gets and what it gives back. A panel is a function
//! `show(ui, &mut ItsState, &mut PanelCtx, …)`: it owns its state, reads
//! the session through the narrow `PanelCtx`, and asks for anything
//! beyond its own state (the rig, another panel, the solver, the status
//! bar) by sending a `Command`. `App::show` applies the commands after the
//! panels ran, so no panel reaches into another's state (as rerun's panels
//! send `SystemCommand`s).

use super::rig::{CalReply, DeviceStatus, RigCmd};
use super::settings::Settings;
use super::solver::SolveTask;
use crate::run::state::{RunAction, RunState};
use crate::solve_run::RunSolveSettings;
use std::path::PathBuf;
use std::time::Instant;

/// The session as the panels see it.
pub struct PanelCtx<'a> {
    /// The saved settings: the panels' forms edit them in place (they are
    /// the operator's choices, not another panel's state).
    pub settings: &'a mut Settings,
    pub run_state: RunState,
    /// What the rig thread is busy with, if anything.
    pub busy: Option<&'a str>,
    /// The rig thread runs (commands to it are not dropped).
    pub has_rig: bool,
    /// The rig runs and its devices are up.
    pub rig_ready: bool,
    pub simulated: bool,
    pub status: &'a DeviceStatus,
    /// The solver's tasks (queued, running and finished).
    pub solves: &'a [SolveTask],
    /// The commands sent this frame (`App::show` applies them).
    pub(super) out: &'a mut Vec<Command>,
}

impl PanelCtx<'_> {
    /// Asks the app for something; it is done after the panels ran.
    pub fn send(&mut self, c: Command) {
        self.out.push(c);
    }

    /// Whether a solve of `dir` is queued or running.
    pub fn solving(&self, dir: &std::path::Path) -> bool {
        self.solves.iter().any(|t| t.active() && t.run_dir == dir)
    }
}

/// What a panel asks the app to do.
pub enum Command {
    /// A run button: Calibrate switches to the wizard, Trigger checks the
    /// athlete ID first, Stop starts the Stop-to-results clock.
    Press(RunAction),
    /// Straight to the rig thread.
    Rig(RigCmd),
    /// The operator's answer to the calibration wizard's step.
    CalReply(CalReply),
    /// The LED on or off (shown so before the rig's next status).
    Led(bool),
    /// The rig thread is about to be busy (until its next Busy event).
    Busy(String),
    /// Open a run on the feedback screen and show it.
    OpenInFeedback(PathBuf),
    /// Store a mean window in a run's run.json.
    SaveMeanWindow {
        dir: PathBuf,
        from_s: f64,
        to_s: f64,
    },
    /// Queue a solve; `since` is when its clock starts.
    Solve {
        dir: PathBuf,
        /// Boxed: the settings are far larger than any other command.
        settings: Box<RunSolveSettings>,
        since: Instant,
    },
    CancelSolve(u64),
    DismissWriteFailure,
}
