//! Old path of `crate::solve_run`.
// moved: issue 14 re-export
pub use crate::solve_run::{
    LABELLED_DIR, RunSolveSettings, SETTINGS_FILE, Solved, StoredResult, queue_job, results_dir,
    solve_saved_run as solve_run, stored_results, stored_results_count,
};
