//! Force calibrations as files kept in the session folder and reusable later.
//! The calibration itself and the counts→units conversion are
//! `acquisition::units`'s (the DAQ reader converts with them).

use crate::acquisition::units::{CALIBRATION_SCHEMA, CALIBRATION_VERSION, ForceCalibration};
use crate::files::{StoreError, read_json, write_json_atomic};
use std::path::{Path, PathBuf};

impl ForceCalibration {
    pub fn save(&self, path: &Path) -> Result<(), StoreError> {
        write_json_atomic(path, self)
    }

    pub fn load(path: &Path) -> Result<Self, StoreError> {
        let c: Self = read_json(
            path,
            CALIBRATION_SCHEMA,
            CALIBRATION_VERSION,
            "force calibration",
        )?;
        for (k, b) in c.blocks.iter().enumerate() {
            if !(b.gain_counts_per_n.is_finite()
                && b.gain_counts_per_n.abs() > 1e-9
                && b.offset_counts.is_finite())
            {
                return Err(StoreError::Invalid(format!(
                    "{}: block {} has an unusable gain {}",
                    path.display(),
                    k + 1,
                    b.gain_counts_per_n
                )));
            }
        }
        Ok(c)
    }

    /// The newest calibration in a session folder's `calibration/`.
    pub fn latest_in(session: &Path) -> Option<(PathBuf, Self)> {
        let dir = session.join("calibration");
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .ok()?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        files.sort();
        while let Some(p) = files.pop() {
            if let Ok(c) = Self::load(&p) {
                return Some((p, c));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_files_are_errors() {
        let dir = std::env::temp_dir().join(format!("poolside-cal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("c.json");
        std::fs::write(&p, "{ not json").unwrap();
        assert!(matches!(
            ForceCalibration::load(&p),
            Err(StoreError::BadJson { .. })
        ));
        std::fs::write(&p, r#"{"schema":"poolside.run","schema_version":1}"#).unwrap();
        assert!(matches!(
            ForceCalibration::load(&p),
            Err(StoreError::WrongSchema { .. })
        ));
        std::fs::write(
            &p,
            r#"{"schema":"poolside.calibration","schema_version":99}"#,
        )
        .unwrap();
        let e = ForceCalibration::load(&p).unwrap_err();
        assert!(e.to_string().contains("newer"), "{e}");
        let mut c = ForceCalibration::nominal();
        c.blocks[1].gain_counts_per_n = 0.0;
        c.save(&p).unwrap();
        assert!(
            ForceCalibration::load(&p)
                .unwrap_err()
                .to_string()
                .contains("block 2")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
