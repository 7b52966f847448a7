//! Old path of `crate::solve_run`.
// moved: issue 14 re-export
pub use crate::run::results::{LABELLED_DIR, results_dir};
// moved: issue 14 re-export
pub use crate::solve_run::{
    RunSolveSettings, SETTINGS_FILE, Solved, StoredResult, queue_job, solve_saved_run as solve_run,
    stored_results, stored_results_count,
};
