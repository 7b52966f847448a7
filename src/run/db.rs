//! The SQLite index of sessions, athletes and runs with their headline
//! figures (iDAQ kept a spreadsheet of every run). The run folders are the
//! truth; the database can always be rebuilt from them.

use crate::model::quality::Verdict;
use crate::run::layout::RUN_FILE;
use crate::run::results::Results;
use crate::run::store::{RunMeta, RunStatus, run_order_key};
use rusqlite::{Connection, ErrorCode, params};
use std::path::{Path, PathBuf};
use std::time::Duration;

pub const DB_FILE: &str = "poolside.sqlite";

/// One solve's headline figures (from its `results.json`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ResultRow {
    pub session: String,
    pub run_id: String,
    /// "" for the default solve.
    pub label: String,
    /// The folder holding its results.json.
    pub folder: String,
    pub solved_wall: String,
    /// `verdict == "valid"`.
    pub valid: bool,
    /// `valid`, `questionable` or `invalid`: the figures below are stored
    /// as computed, and a reader shows none of an invalid row's.
    pub verdict: String,
    /// The first reason behind a verdict other than valid.
    pub reason: String,
    pub mean_thrust_n: Option<f64>,
    pub peak_thrust_n: Option<f64>,
    pub work_out_j: Option<f64>,
    pub muscle_work_j: Option<f64>,
    pub propulsive_efficiency: Option<f64>,
    pub strouhal: Option<f64>,
    pub kick_frequency_hz: Option<f64>,
    pub kick_amplitude_m: Option<f64>,
    pub mean_max_activity: Option<f64>,
    pub cost_of_transport_j_per_m: Option<f64>,
}

impl ResultRow {
    /// The row for a solve's results record.
    pub fn from_results(
        session: &str,
        run_id: &str,
        label: &str,
        folder: &Path,
        r: &Results,
    ) -> Self {
        use crate::run::results::Figure as F;
        Self {
            session: session.into(),
            run_id: run_id.into(),
            label: label.into(),
            folder: folder.to_string_lossy().into_owned(),
            solved_wall: chrono::Local::now().to_rfc3339(),
            valid: r.verdict() == Verdict::Valid,
            verdict: r.verdict().as_str().into(),
            reason: r.quality.reason().into(),
            mean_thrust_n: r.value(F::MeanThrust),
            peak_thrust_n: r.value(F::PeakThrust),
            work_out_j: r.value(F::WorkOut),
            muscle_work_j: r.value(F::MuscleWork),
            propulsive_efficiency: r.value(F::PropulsiveEfficiency),
            strouhal: r.value(F::Strouhal),
            kick_frequency_hz: r.value(F::KickFrequency),
            kick_amplitude_m: r.value(F::KickAmplitude),
            mean_max_activity: r.value(F::MeanMaxActivity),
            cost_of_transport_j_per_m: r.value(F::CostPerMetre),
        }
    }
}

pub struct Database {
    conn: Connection,
    /// The database file, absolute: its folder is the data root.
    path: PathBuf,
    patience: Patience,
    /// Set when the file was not a usable database and was rebuilt from
    /// the run folders: what was found and where the bad file was kept.
    pub rebuilt: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    pub session: String,
    pub run_id: String,
    pub athlete_id: String,
    /// Absolute (older entries, relative to some working directory, are
    /// resolved on reading).
    pub folder: String,
    pub status: String,
    pub created_wall: String,
    pub duration_s: f64,
    pub mean_velocity_m_s: Option<f64>,
    pub distance_m: Option<f64>,
    pub mean_force_n: Option<f64>,
    pub description: String,
    pub comments: String,
}

/// How long a locked database (another poolside writing) is waited for:
/// SQLite's busy handler waits up to `busy` for each statement, and a
/// statement still refused is tried `tries` times in all, a short pause
/// between, so a caller gives up after about `tries × busy`.
#[derive(Debug, Clone, Copy)]
pub struct Patience {
    pub busy: Duration,
    pub tries: u32,
}

/// 3 tries of 2 s: a writer waits about 6 s for a locked index before it
/// gives up (the run folder is written either way).
pub const PATIENCE: Patience = Patience {
    busy: Duration::from_secs(2),
    tries: 3,
};

fn is_locked(e: &rusqlite::Error) -> bool {
    matches!(
        e.sqlite_error_code(),
        Some(ErrorCode::DatabaseBusy | ErrorCode::DatabaseLocked)
    )
}

fn is_not_a_database(e: &rusqlite::Error) -> bool {
    matches!(
        e.sqlite_error_code(),
        Some(ErrorCode::NotADatabase | ErrorCode::DatabaseCorrupt)
    )
}

/// `p` as an absolute path (symlinks resolved where it exists), so that
/// the index does not depend on the working directory it was written from.
pub fn absolute_path(p: &Path) -> PathBuf {
    std::fs::canonicalize(p)
        .or_else(|_| std::path::absolute(p))
        .unwrap_or_else(|_| p.to_path_buf())
}

const SCHEMA_SQL: &str = "PRAGMA journal_mode=WAL;
             CREATE TABLE IF NOT EXISTS sessions (
                 name TEXT PRIMARY KEY, path TEXT NOT NULL);
             CREATE TABLE IF NOT EXISTS athletes (
                 id TEXT PRIMARY KEY);
             CREATE TABLE IF NOT EXISTS runs (
                 session TEXT NOT NULL REFERENCES sessions(name),
                 run_id TEXT NOT NULL,
                 athlete_id TEXT NOT NULL REFERENCES athletes(id),
                 folder TEXT NOT NULL,
                 status TEXT NOT NULL,
                 created_wall TEXT NOT NULL,
                 duration_s REAL NOT NULL,
                 mean_velocity_m_s REAL,
                 distance_m REAL,
                 mean_force_n REAL,
                 description TEXT NOT NULL,
                 comments TEXT NOT NULL,
                 PRIMARY KEY (session, run_id));
             CREATE TABLE IF NOT EXISTS results (
                 session TEXT NOT NULL,
                 run_id TEXT NOT NULL,
                 label TEXT NOT NULL,
                 folder TEXT NOT NULL,
                 solved_wall TEXT NOT NULL,
                 valid INTEGER NOT NULL,
                 mean_thrust_n REAL,
                 peak_thrust_n REAL,
                 work_out_j REAL,
                 muscle_work_j REAL,
                 propulsive_efficiency REAL,
                 strouhal REAL,
                 kick_frequency_hz REAL,
                 kick_amplitude_m REAL,
                 mean_max_activity REAL,
                 cost_of_transport_j_per_m REAL,
                 PRIMARY KEY (session, run_id, label));";

impl Database {
    /// Opens (or creates) the index. A locked file is waited for (see
    /// [`PATIENCE`]); a file that is not a database, or fails SQLite's
    /// check, is renamed aside and the index rebuilt from the run folders
    /// under its folder, with [`Database::rebuilt`] saying so.
    pub fn open(path: &Path) -> Result<Self, String> {
        Self::open_with(path, PATIENCE)
    }

    pub fn open_with(path: &Path, patience: Patience) -> Result<Self, String> {
        let path = absolute_path(path);
        let mut tries = 0;
        loop {
            match Self::open_checked(&path, patience) {
                Ok(db) => return Ok(db),
                // Another process may be creating the file this instant
                // (its first page half-written): only a file that stays
                // unreadable is set aside, else that process's rows would
                // go to the file set aside.
                Err((_, true)) if tries < 3 => {
                    tries += 1;
                    std::thread::sleep(Duration::from_millis(200));
                }
                Err((e, true)) => return Self::rebuild(&path, patience, &e),
                Err((e, false)) => return Err(e),
            }
        }
    }

    /// The bool in the error: the file is not a usable database.
    fn open_checked(path: &Path, patience: Patience) -> Result<Self, (String, bool)> {
        let conn = Connection::open(path)
            .map_err(|e| (format!("{}: {e}", path.display()), is_not_a_database(&e)))?;
        conn.busy_timeout(patience.busy)
            .map_err(|e| (e.to_string(), false))?;
        let db = Self {
            conn,
            path: path.to_path_buf(),
            patience,
            rebuilt: None,
        };
        let fail = |e: String| (format!("{}: {e}", path.display()), false);
        let bad = |e: &rusqlite::Error| (format!("{}: {e}", path.display()), is_not_a_database(e));
        // quick_check reads every page: a torn or overwritten file is found
        // here, not by a query that later returns fewer rows.
        let check: String = db
            .retry_raw(|c| c.query_row("PRAGMA quick_check", [], |r| r.get(0)))
            .map_err(|e| bad(&e))?;
        if check != "ok" {
            return Err((
                format!("{}: SQLite's check failed: {check}", path.display()),
                true,
            ));
        }
        db.retry_raw(|c| c.execute_batch(SCHEMA_SQL))
            .map_err(|e| bad(&e))?;
        // Databases written before the verdict existed gain its columns;
        // their rows say they were never checked.
        for (col, decl) in [
            ("verdict", "TEXT NOT NULL DEFAULT 'questionable'"),
            (
                "reason",
                "TEXT NOT NULL DEFAULT 'solved before quality checks existed'",
            ),
        ] {
            let has: bool = db
                .retry_raw(|c| {
                    c.prepare("SELECT 1 FROM pragma_table_info('results') WHERE name = ?1")
                        .and_then(|mut q| q.exists(params![col]))
                })
                .map_err(|e| fail(e.to_string()))?;
            if !has {
                db.retry_raw(|c| {
                    c.execute_batch(&format!("ALTER TABLE results ADD COLUMN {col} {decl}"))
                })
                .map_err(|e| fail(e.to_string()))?;
            }
        }
        Ok(db)
    }

    /// Runs `f`, again after a pause while the database stays locked
    /// beyond the busy handler's wait.
    fn retry_raw<T>(
        &self,
        mut f: impl FnMut(&Connection) -> rusqlite::Result<T>,
    ) -> rusqlite::Result<T> {
        let mut tries = 1;
        loop {
            match f(&self.conn) {
                Err(e) if is_locked(&e) && tries < self.patience.tries.max(1) => {
                    tries += 1;
                    std::thread::sleep(Duration::from_millis(100));
                }
                r => return r,
            }
        }
    }

    /// As [`Self::retry_raw`], with a locked database's error saying how
    /// long it was waited for.
    fn retry<T>(&self, f: impl FnMut(&Connection) -> rusqlite::Result<T>) -> Result<T, String> {
        self.retry_raw(f).map_err(|e| {
            if is_locked(&e) {
                let p = self.patience;
                format!(
                    "{}: {e} (another program holds it; waited {} × {:.1} s)",
                    self.path.display(),
                    p.tries.max(1),
                    p.busy.as_secs_f64()
                )
            } else {
                format!("{}: {e}", self.path.display())
            }
        })
    }

    /// Keeps the bad file (and its journal) beside under a new name, makes
    /// a new database and indexes every run folder under the data root.
    fn rebuild(path: &Path, patience: Patience, why: &str) -> Result<Self, String> {
        let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%SZ");
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let aside = path.with_file_name(format!("{name}.bad-{stamp}-{}", std::process::id()));
        std::fs::rename(path, &aside).map_err(|e| {
            format!(
                "{why}; it could not be moved aside to rebuild the index: {}: {e}",
                aside.display()
            )
        })?;
        for side in ["-wal", "-shm"] {
            let from = path.with_file_name(format!("{name}{side}"));
            if from.exists() {
                let _ = std::fs::rename(
                    &from,
                    aside.with_file_name(format!(
                        "{}{side}",
                        aside.file_name().unwrap_or_default().to_string_lossy()
                    )),
                );
            }
        }
        let mut db = Self::open_checked(path, patience).map_err(|e| e.0)?;
        let root = path.parent().unwrap_or(Path::new("."));
        let found = db.index_folders(root);
        db.rebuilt = Some(format!(
            "{why}; kept it as {} and rebuilt the index from the run folders: {}",
            aside.display(),
            found
        ));
        Ok(db)
    }

    /// Indexes every run folder (`<root>/<session>/<run>/run.json`) and
    /// its solves; says how many, and which could not be read.
    fn index_folders(&self, root: &Path) -> String {
        let (mut runs, mut solves, mut skipped) = (0, 0, Vec::new());
        let dirs = |p: &Path| -> Vec<PathBuf> {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .into_iter()
                .flatten()
                .flatten()
                .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect();
            v.sort();
            v
        };
        for session in dirs(root) {
            for run in dirs(&session) {
                if !run.join(RUN_FILE).exists() {
                    continue;
                }
                let meta = match RunMeta::load(&run) {
                    Ok(m) => m,
                    Err(e) => {
                        skipped.push(e.to_string());
                        continue;
                    }
                };
                if let Err(e) = self.index_run(&session, &run, &meta) {
                    skipped.push(e);
                    continue;
                }
                runs += 1;
                let labelled = dirs(&run.join(crate::run::results::LABELLED_DIR));
                let mut outs = vec![(String::new(), run.clone())];
                outs.extend(labelled.into_iter().map(|d| {
                    let l = d
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    (l, d)
                }));
                for (label, dir) in outs {
                    let Ok(r) = Results::read(&dir) else {
                        continue;
                    };
                    let mut row =
                        ResultRow::from_results(&meta.session, &meta.run_id, &label, &dir, &r);
                    // When it was solved, as near as the folder tells.
                    if let Ok(t) = std::fs::metadata(dir.join(crate::run::results::RESULTS_FILE))
                        .and_then(|m| m.modified())
                    {
                        row.solved_wall = chrono::DateTime::<chrono::Local>::from(t).to_rfc3339();
                    }
                    match self.record_result(&row) {
                        Ok(()) => solves += 1,
                        Err(e) => skipped.push(e),
                    }
                }
            }
        }
        let mut s = format!("{runs} runs and {solves} solves under {}", root.display());
        if !skipped.is_empty() {
            s.push_str(&format!(
                "; {} left out: {}",
                skipped.len(),
                skipped.join("; ")
            ));
        }
        s
    }

    /// A folder from an older index, relative to whatever the working
    /// directory was: the layout's place under the data root where it is
    /// there, else as seen from here, else the layout's place.
    fn resolve_folder(&self, folder: &str, session: &str, run_id: &str, label: &str) -> String {
        let p = Path::new(folder);
        if p.is_absolute() {
            return folder.to_string();
        }
        let root = self.path.parent().unwrap_or(Path::new("/"));
        let mut layout = root.join(session).join(run_id);
        if !label.is_empty() {
            layout = layout.join(crate::run::results::LABELLED_DIR).join(label);
        }
        let here = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
        let pick = if layout.exists() || !here.exists() {
            layout
        } else {
            here
        };
        pick.to_string_lossy().into_owned()
    }

    /// Inserts or updates one run (and its session and athlete).
    pub fn index_run(
        &self,
        session_path: &Path,
        run_dir: &Path,
        m: &RunMeta,
    ) -> Result<(), String> {
        let status = match m.status {
            RunStatus::Recording => "recording",
            RunStatus::Complete => "complete",
            RunStatus::Recovered => "recovered",
        };
        let session_path = absolute_path(session_path);
        let run_dir = absolute_path(run_dir);
        self.retry(|c| {
            c.execute(
                "INSERT INTO sessions(name, path) VALUES (?1, ?2)
                 ON CONFLICT(name) DO UPDATE SET path = excluded.path",
                params![m.session, session_path.to_string_lossy()],
            )
        })?;
        self.retry(|c| {
            c.execute(
                "INSERT OR IGNORE INTO athletes(id) VALUES (?1)",
                params![m.athlete_id],
            )
        })?;
        self.retry(|c| {
            c.execute(
                "INSERT INTO runs VALUES (?1,?2,?3,?4,?5,?6,?7,?8,?9,?10,?11,?12)
                 ON CONFLICT(session, run_id) DO UPDATE SET
                   status=excluded.status, duration_s=excluded.duration_s,
                   mean_velocity_m_s=excluded.mean_velocity_m_s, distance_m=excluded.distance_m,
                   mean_force_n=excluded.mean_force_n, description=excluded.description,
                   comments=excluded.comments, folder=excluded.folder",
                params![
                    m.session,
                    m.run_id,
                    m.athlete_id,
                    run_dir.to_string_lossy(),
                    status,
                    m.created_wall,
                    m.duration_s,
                    m.summary.mean_velocity_m_s,
                    m.summary.distance_m,
                    m.summary.mean_force_n,
                    m.description,
                    m.comments
                ],
            )
        })?;
        Ok(())
    }

    /// Records one solve's headline figures (`label` "" for the default
    /// solve), replacing an earlier solve with the same label.
    pub fn record_result(&self, r: &ResultRow) -> Result<(), String> {
        let folder = absolute_path(Path::new(&r.folder));
        self.retry(|c| {
            c.execute(
                "INSERT OR REPLACE INTO results (session, run_id, label, folder, solved_wall,
                   valid, mean_thrust_n, peak_thrust_n, work_out_j, muscle_work_j,
                   propulsive_efficiency, strouhal, kick_frequency_hz, kick_amplitude_m,
                   mean_max_activity, cost_of_transport_j_per_m, verdict, reason)
                 VALUES (?1,?2,?3,?4,?5,?6,?7,?8,?9,?10,?11,?12,?13,?14,?15,?16,?17,?18)",
                params![
                    r.session,
                    r.run_id,
                    r.label,
                    folder.to_string_lossy(),
                    r.solved_wall,
                    r.valid,
                    r.mean_thrust_n,
                    r.peak_thrust_n,
                    r.work_out_j,
                    r.muscle_work_j,
                    r.propulsive_efficiency,
                    r.strouhal,
                    r.kick_frequency_hz,
                    r.kick_amplitude_m,
                    r.mean_max_activity,
                    r.cost_of_transport_j_per_m,
                    r.verdict,
                    r.reason
                ],
            )
        })?;
        Ok(())
    }

    /// Every recorded solve, by session, run (by its number) and label.
    pub fn results(&self) -> Result<Vec<ResultRow>, String> {
        let mut rows = self.retry(|c| {
            let mut st = c.prepare(
                "SELECT session, run_id, label, folder, solved_wall, valid, mean_thrust_n,
                   peak_thrust_n, work_out_j, muscle_work_j, propulsive_efficiency, strouhal,
                   kick_frequency_hz, kick_amplitude_m, mean_max_activity,
                   cost_of_transport_j_per_m, verdict, reason
                 FROM results",
            )?;
            let rows = st.query_map([], |r| {
                Ok(ResultRow {
                    session: r.get(0)?,
                    run_id: r.get(1)?,
                    label: r.get(2)?,
                    folder: r.get(3)?,
                    solved_wall: r.get(4)?,
                    valid: r.get(5)?,
                    mean_thrust_n: r.get(6)?,
                    peak_thrust_n: r.get(7)?,
                    work_out_j: r.get(8)?,
                    muscle_work_j: r.get(9)?,
                    propulsive_efficiency: r.get(10)?,
                    strouhal: r.get(11)?,
                    kick_frequency_hz: r.get(12)?,
                    kick_amplitude_m: r.get(13)?,
                    mean_max_activity: r.get(14)?,
                    cost_of_transport_j_per_m: r.get(15)?,
                    verdict: r.get(16)?,
                    reason: r.get(17)?,
                })
            })?;
            rows.collect::<Result<Vec<_>, _>>()
        })?;
        for r in &mut rows {
            r.folder = self.resolve_folder(&r.folder, &r.session, &r.run_id, &r.label);
        }
        rows.sort_by(|a, b| {
            (&a.session, run_order_key(&a.run_id), &a.label).cmp(&(
                &b.session,
                run_order_key(&b.run_id),
                &b.label,
            ))
        });
        Ok(rows)
    }

    /// Every indexed run, oldest first (by creation time, then number).
    pub fn runs(&self) -> Result<Vec<RunRow>, String> {
        let mut rows = self.retry(|c| {
            let mut st = c.prepare(
                "SELECT session, run_id, athlete_id, folder, status, created_wall, duration_s,
                        mean_velocity_m_s, distance_m, mean_force_n, description, comments
                 FROM runs",
            )?;
            let rows = st.query_map([], |r| {
                Ok(RunRow {
                    session: r.get(0)?,
                    run_id: r.get(1)?,
                    athlete_id: r.get(2)?,
                    folder: r.get(3)?,
                    status: r.get(4)?,
                    created_wall: r.get(5)?,
                    duration_s: r.get(6)?,
                    mean_velocity_m_s: r.get(7)?,
                    distance_m: r.get(8)?,
                    mean_force_n: r.get(9)?,
                    description: r.get(10)?,
                    comments: r.get(11)?,
                })
            })?;
            rows.collect::<Result<Vec<_>, _>>()
        })?;
        for r in &mut rows {
            r.folder = self.resolve_folder(&r.folder, &r.session, &r.run_id, "");
        }
        rows.sort_by(|a, b| {
            (&a.created_wall, run_order_key(&a.run_id))
                .cmp(&(&b.created_wall, run_order_key(&b.run_id)))
        });
        Ok(rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_and_update() {
        let d = std::env::temp_dir().join(format!("poolside-db-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let db = Database::open(&d.join(DB_FILE)).unwrap();
        let mut m = RunMeta {
            session: "2026-12-14_x".into(),
            run_id: "r1".into(),
            athlete_id: "A1".into(),
            ..Default::default()
        };
        db.index_run(&d, &d.join("r1"), &m).unwrap();
        m.status = RunStatus::Complete;
        m.summary.mean_velocity_m_s = Some(1.9);
        db.index_run(&d, &d.join("r1"), &m).unwrap();
        let rows = db.runs().unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].status, "complete");
        assert_eq!(rows[0].mean_velocity_m_s, Some(1.9));
        let v = Results {
            mean_thrust_n: Some(99.1),
            quality: crate::model::quality::Quality::from_checks(Vec::new()),
            ..Default::default()
        };
        let r = ResultRow::from_results("2026-12-14_x", "r1", "", &d.join("r1"), &v);
        db.record_result(&r).unwrap();
        let strong = ResultRow {
            label: "strong".into(),
            mean_thrust_n: Some(98.0),
            ..r.clone()
        };
        db.record_result(&strong).unwrap();
        // Re-solving a label replaces its row; other labels stay.
        db.record_result(&ResultRow {
            mean_thrust_n: Some(100.0),
            ..r.clone()
        })
        .unwrap();
        let res = db.results().unwrap();
        assert_eq!(res.len(), 2);
        assert_eq!(res[0].label, "");
        assert_eq!(res[0].mean_thrust_n, Some(100.0));
        assert_eq!(res[0].muscle_work_j, None);
        assert!(res[0].valid);
        assert_eq!(res[0].verdict, "valid");
        assert_eq!(res[1].mean_thrust_n, Some(98.0));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_old_database_gains_the_verdict_columns() {
        let d = std::env::temp_dir().join(format!("poolside-db-old-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join(DB_FILE);
        {
            let c = Connection::open(&p).unwrap();
            c.execute_batch(
                "CREATE TABLE results (session TEXT NOT NULL, run_id TEXT NOT NULL,
                 label TEXT NOT NULL, folder TEXT NOT NULL, solved_wall TEXT NOT NULL,
                 valid INTEGER NOT NULL, mean_thrust_n REAL, peak_thrust_n REAL,
                 work_out_j REAL, muscle_work_j REAL, propulsive_efficiency REAL,
                 strouhal REAL, kick_frequency_hz REAL, kick_amplitude_m REAL,
                 mean_max_activity REAL, cost_of_transport_j_per_m REAL,
                 PRIMARY KEY (session, run_id, label));
                 INSERT INTO results VALUES ('s','r','','f','w',1,15843.0,NULL,NULL,NULL,
                   NULL,NULL,NULL,NULL,NULL,NULL);",
            )
            .unwrap();
        }
        let db = Database::open(&p).unwrap();
        let rows = db.results().unwrap();
        assert_eq!(rows[0].verdict, "questionable");
        assert!(rows[0].reason.contains("before"));
        // Opening again does not add them twice.
        Database::open(&p).unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("poolside-db-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn meta(session: &str, run_id: &str) -> RunMeta {
        RunMeta {
            session: session.into(),
            run_id: run_id.into(),
            athlete_id: "A1".into(),
            created_wall: "2026-12-14T10:00:00+00:00".into(),
            ..Default::default()
        }
    }

    #[test]
    fn folders_are_stored_absolute_and_old_relative_ones_resolved() {
        let d = scratch("abs");
        let db = Database::open(&d.join(DB_FILE)).unwrap();
        // Written from a relative path: stored against the working directory.
        db.index_run(
            Path::new("rel-session"),
            Path::new("rel-session/r1"),
            &meta("rel-session", "r1"),
        )
        .unwrap();
        let rows = db.runs().unwrap();
        let cwd = std::env::current_dir().unwrap();
        assert_eq!(Path::new(&rows[0].folder), cwd.join("rel-session/r1"));
        // An index written by an older poolside, from some other working
        // directory: the run is found where the layout puts it.
        let run = d
            .join("2026-12-14_x")
            .join("2026-December-14_Athlete_A1_001");
        std::fs::create_dir_all(run.join("results").join("strong")).unwrap();
        db.conn
            .execute_batch(
                "INSERT INTO sessions VALUES ('2026-12-14_x', 'poolside-data/2026-12-14_x');
                 INSERT OR IGNORE INTO athletes VALUES ('A1');
                 INSERT INTO runs VALUES ('2026-12-14_x','2026-December-14_Athlete_A1_001','A1',
                   'poolside-data/2026-12-14_x/2026-December-14_Athlete_A1_001','complete',
                   '2026-12-14T09:00:00+00:00',1.0,NULL,NULL,NULL,'','');
                 INSERT INTO results (session, run_id, label, folder, solved_wall, valid)
                   VALUES ('2026-12-14_x','2026-December-14_Athlete_A1_001','strong',
                   'poolside-data/2026-12-14_x/2026-December-14_Athlete_A1_001/results/strong','w',1);",
            )
            .unwrap();
        let rows = db.runs().unwrap();
        assert_eq!(rows[0].run_id, "2026-December-14_Athlete_A1_001");
        assert_eq!(Path::new(&rows[0].folder), run);
        let res = db.results().unwrap();
        assert_eq!(
            Path::new(&res[0].folder),
            run.join("results").join("strong")
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn runs_and_results_sort_by_run_number() {
        let d = scratch("order");
        let db = Database::open(&d.join(DB_FILE)).unwrap();
        for n in [1000, 999, 1001, 2] {
            let id = format!("2026-December-14_Athlete_A1_{n:03}");
            db.index_run(&d, &d.join(&id), &meta("s", &id)).unwrap();
            let r = ResultRow {
                session: "s".into(),
                run_id: id.clone(),
                folder: d.join(&id).to_string_lossy().into_owned(),
                ..Default::default()
            };
            db.record_result(&r).unwrap();
        }
        let num = |id: &str| id.rsplit('_').next().unwrap().parse::<u32>().unwrap();
        let runs: Vec<u32> = db.runs().unwrap().iter().map(|r| num(&r.run_id)).collect();
        assert_eq!(runs, [2, 999, 1000, 1001]);
        let res: Vec<u32> = db
            .results()
            .unwrap()
            .iter()
            .map(|r| num(&r.run_id))
            .collect();
        assert_eq!(res, [2, 999, 1000, 1001]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_locked_database_is_waited_for_then_refused_with_the_wait_stated() {
        let d = scratch("locked");
        let p = d.join(DB_FILE);
        let patient = Patience {
            busy: Duration::from_millis(300),
            tries: 6,
        };
        let db = Database::open_with(&p, patient).unwrap();
        // Another writer holds the write lock for 1 s, then lets go.
        let hold = |for_s: f64| {
            let p = p.clone();
            let (tx, rx) = std::sync::mpsc::channel();
            let h = std::thread::spawn(move || {
                let c = Connection::open(&p).unwrap();
                c.execute_batch("BEGIN EXCLUSIVE").unwrap();
                tx.send(()).unwrap();
                std::thread::sleep(Duration::from_secs_f64(for_s));
                c.execute_batch("COMMIT").unwrap();
            });
            rx.recv().unwrap();
            h
        };
        let h = hold(1.0);
        let t0 = std::time::Instant::now();
        db.index_run(&d, &d.join("r1"), &meta("s", "r1")).unwrap();
        let waited = t0.elapsed().as_secs_f64();
        h.join().unwrap();
        println!("lock held 1.0 s: the write waited {waited:.2} s and went through");
        assert!(
            waited >= 0.9,
            "the write went through a held lock ({waited} s)"
        );
        assert_eq!(db.runs().unwrap().len(), 1, "the waited-for row is kept");
        // Held beyond the patience: an error naming the file and the wait.
        let impatient = Database::open_with(
            &p,
            Patience {
                busy: Duration::from_millis(200),
                tries: 2,
            },
        )
        .unwrap();
        let h = hold(1.5);
        let t0 = std::time::Instant::now();
        let e = impatient
            .index_run(&d, &d.join("r2"), &meta("s", "r2"))
            .unwrap_err();
        let waited = t0.elapsed().as_secs_f64();
        h.join().unwrap();
        println!("lock held 1.5 s, patience 2 × 0.2 s: refused after {waited:.2} s: {e}");
        assert!(
            e.contains("locked") && e.contains("waited 2 × 0.2 s"),
            "{e}"
        );
        assert!(e.contains(DB_FILE), "{e}");
        assert!((0.35..1.4).contains(&waited), "gave up after {waited} s");
        assert_eq!(db.runs().unwrap().len(), 1);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_garbage_database_is_kept_aside_and_rebuilt_from_the_run_folders() {
        let d = scratch("garbage");
        let session = d.join("2026-12-14_x");
        let run = session.join("2026-December-14_Athlete_A1_001");
        let run2 = session.join("2026-December-14_Athlete_A1_002");
        let broken = session.join("2026-December-14_Athlete_A1_003");
        for r in [&run, &run2, &broken] {
            std::fs::create_dir_all(r).unwrap();
        }
        meta("2026-12-14_x", "2026-December-14_Athlete_A1_001")
            .save(&run)
            .unwrap();
        let mut m2 = meta("2026-12-14_x", "2026-December-14_Athlete_A1_002");
        m2.summary.mean_velocity_m_s = Some(1.7);
        m2.save(&run2).unwrap();
        std::fs::write(broken.join(RUN_FILE), "{ not json").unwrap();
        let solved = Results {
            mean_thrust_n: Some(42.0),
            quality: crate::model::quality::Quality::from_checks(Vec::new()),
            ..Default::default()
        };
        std::fs::write(
            run2.join(crate::run::results::RESULTS_FILE),
            solved.to_json_pretty(),
        )
        .unwrap();
        let p = d.join(DB_FILE);
        let garbage: Vec<u8> = (0..8192u32).map(|i| (i * 7919 % 251) as u8).collect();
        std::fs::write(&p, &garbage).unwrap();

        let db = Database::open(&p).unwrap();
        let w = db.rebuilt.clone().expect("the rebuild is reported");
        println!("{w}");
        assert!(w.contains("2 runs and 1 solves"), "{w}");
        assert!(w.contains("1 left out") && w.contains("A1_003"), "{w}");
        let rows = db.runs().unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].mean_velocity_m_s, Some(1.7));
        assert_eq!(Path::new(&rows[1].folder), run2);
        assert_eq!(db.results().unwrap()[0].mean_thrust_n, Some(42.0));
        // The bad file is kept, byte for byte, under the name the warning gives.
        let aside: Vec<PathBuf> = std::fs::read_dir(&d)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.to_string_lossy().contains(".bad-"))
            .collect();
        assert_eq!(aside.len(), 1, "{aside:?}");
        assert!(w.contains(&aside[0].display().to_string()), "{w}");
        assert_eq!(std::fs::read(&aside[0]).unwrap(), garbage);
        drop(db);
        // The new index is a good one: opening again rebuilds nothing.
        assert!(Database::open(&p).unwrap().rebuilt.is_none());

        // A real database cut short in the middle (a torn copy) too.
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len().min(4096) / 2 + 100]).unwrap();
        let _ = std::fs::remove_file(d.join(format!("{DB_FILE}-wal")));
        let db = Database::open(&p).unwrap();
        assert!(db.rebuilt.is_some());
        assert_eq!(db.runs().unwrap().len(), 2);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
