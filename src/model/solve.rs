//! Old path of the solver chain and its run-folder tool.
// moved: issue 14 re-export
pub use super::chain::{
    CUTOFF_PER_KICK, KickResult, MAX_GAP_S, Smoothing, SolveError, SolveInput, SolveOutput,
    SolveSettings, VelocityInput, summary,
};
// moved: issue 14 re-export
pub use super::chain::solve_chain as solve;
// moved: issue 14 re-export
pub use crate::run::results::{RESULTS_FILE, RESULTS_SCHEMA, RESULTS_VERSION, Results};
// moved: issue 14 re-export
pub use crate::solve_run::{
    MUSCLES_FILE, PROBLEMS_FILE, RunOverrides, input_from_run, input_from_run_with,
    muscle_series_csv, write_outputs,
};
