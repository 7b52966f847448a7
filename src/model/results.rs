//! Old path of `crate::run::results`.
// moved: issue 14 re-export
pub use crate::run::results::*;
