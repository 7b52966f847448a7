//! moved: issue 14 re-export (the run controller is `station::controller`).

pub use crate::station::controller::*;
