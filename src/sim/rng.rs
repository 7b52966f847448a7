//! moved: issue 14 re-export (the generator is `crate::rng`: the station's
//! automatic LED mode draws from it too, not only the simulators).

pub use crate::rng::*;
