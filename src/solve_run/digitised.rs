//! The digitiser's points on disk (`digitised.csv` in a run folder): the
//! model parses and prints the text, this reads and writes the file.

use crate::body::points::KinematicsError;
use crate::model::digitise::Digitisation;
use std::path::Path;

fn io_error(path: &Path, e: impl std::fmt::Display) -> KinematicsError {
    KinematicsError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Reads a digitisation saved by [`write_digitisation`].
pub fn read_digitisation(path: &Path) -> Result<Digitisation, KinematicsError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_error(path, e))?;
    Digitisation::parse_csv(&text)
}

/// Replaces the file atomically (a crash leaves the old or the new one).
pub fn write_digitisation(path: &Path, d: &Digitisation) -> Result<(), KinematicsError> {
    crate::files::write_atomic(path, d.to_csv().as_bytes()).map_err(|e| io_error(path, e))
}
