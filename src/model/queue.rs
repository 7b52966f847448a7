//! Old path of `crate::solve_run::queue`.
// moved: issue 14 re-export
pub use crate::solve_run::queue::*;
