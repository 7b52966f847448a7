//! File primitives: atomic JSON writes and schema-checked JSON reads, with
//! errors that name the file and say what is wrong.

use serde::Serialize;
use serde::de::DeserializeOwned;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not valid JSON for a {what}: {message}")]
    BadJson {
        path: PathBuf,
        what: &'static str,
        message: String,
    },
    #[error("{path}: this is a '{found}' file, expected '{expected}'")]
    WrongSchema {
        path: PathBuf,
        expected: &'static str,
        found: String,
    },
    #[error(
        "{path}: schema version {found} is newer than this poolside reads ({supported}); update poolside"
    )]
    UnknownVersion {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    #[error("{path}, line {line}: {message}")]
    BadCsv {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{0}")]
    Invalid(String),
}

impl StoreError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        StoreError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Writes JSON so that a crash leaves either the old file or the new one:
/// temp file in the same folder, fsync, rename, fsync the folder.
pub fn write_json_atomic<T: Serialize>(path: &Path, value: &T) -> Result<(), StoreError> {
    let text = serde_json::to_vec_pretty(value).map_err(|e| StoreError::Invalid(e.to_string()))?;
    write_atomic(path, &text)
}

/// As [`write_atomic`] (a reader sees the old file or the new one, never a
/// part), without waiting for the disk: for files derived from the
/// recording (solver series), which a re-solve makes again. A power cut
/// can lose them; it cannot mix them.
pub fn write_replace(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    replace_via_temp(path, bytes, false)
}

pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    replace_via_temp(path, bytes, true)
}

/// Writes a temporary file beside `path` and renames it over `path`;
/// `durable` waits for the file and its directory to reach the disk.
fn replace_via_temp(path: &Path, bytes: &[u8], durable: bool) -> Result<(), StoreError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let written = std::fs::File::create(&tmp)
        .and_then(|mut f| {
            f.write_all(bytes)?;
            if durable {
                f.sync_all()?;
            }
            Ok(())
        })
        .map_err(|e| StoreError::io(path, e))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| StoreError::io(path, e)));
    if let Err(e) = written {
        // A full disk must not leave a half-written temp file behind.
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if durable && let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Every poolside JSON file starts with these two fields.
#[derive(serde::Deserialize)]
struct Header {
    schema: Option<String>,
    schema_version: Option<u32>,
}

/// Reads a JSON file after checking its schema name and version.
pub fn read_json<T: DeserializeOwned>(
    path: &Path,
    schema: &'static str,
    supported: u32,
    what: &'static str,
) -> Result<T, StoreError> {
    let bytes = std::fs::read(path).map_err(|e| StoreError::io(path, e))?;
    let bad = |e: serde_json::Error| StoreError::BadJson {
        path: path.to_path_buf(),
        what,
        message: e.to_string(),
    };
    let h: Header = serde_json::from_slice(&bytes).map_err(bad)?;
    match h.schema.as_deref() {
        Some(s) if s == schema => {}
        found => {
            return Err(StoreError::WrongSchema {
                path: path.to_path_buf(),
                expected: schema,
                found: found.unwrap_or("(none)").to_string(),
            });
        }
    }
    let Some(v) = h.schema_version.filter(|&v| v > 0) else {
        return Err(StoreError::BadJson {
            path: path.to_path_buf(),
            what,
            message: "no schema_version".into(),
        });
    };
    if v > supported {
        return Err(StoreError::UnknownVersion {
            path: path.to_path_buf(),
            found: v,
            supported,
        });
    }
    serde_json::from_slice(&bytes).map_err(bad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_replace_leaves_no_temp_file_and_the_old_file_whole() {
        let d = std::env::temp_dir().join(format!("poolside-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("run.json");
        write_atomic(&p, b"old").unwrap();
        // A directory where the file should go: the rename fails after
        // the temp file was written.
        let blocked = d.join("blocked");
        std::fs::create_dir_all(blocked.join("inside")).unwrap();
        let e = write_replace(&blocked, b"new").unwrap_err().to_string();
        assert!(e.contains("blocked"), "{e}");
        let left: Vec<String> = std::fs::read_dir(&d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp-"))
            .collect();
        assert!(left.is_empty(), "temp files left: {left:?}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
