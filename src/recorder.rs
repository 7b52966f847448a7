//! moved: issue 14 re-export (the recorder is `station::recorder`).

pub use crate::station::recorder::*;
