//! Issue 13, point 8: read-only inspect, session names, the run counter
//! across processes (the index's own cases are unit tests in src/run/db.rs).

mod common;

use poolside::run::store::{RunMeta, RunStatus, SessionDir};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, SystemTime};

/// Every file and folder under `root`: size, modification time and, for
/// files, the bytes, to show that nothing was written.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, (u64, SystemTime, Vec<u8>)> {
    let mut out = BTreeMap::new();
    let mut todo = vec![root.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            let bytes = if m.is_file() {
                std::fs::read(&p).unwrap()
            } else {
                Vec::new()
            };
            out.insert(p.clone(), (m.len(), m.modified().unwrap(), bytes));
            if m.is_dir() {
                todo.push(p);
            }
        }
    }
    out
}

fn dirs_under(root: &Path) -> Vec<PathBuf> {
    let mut v = vec![root.to_path_buf()];
    let mut i = 0;
    while i < v.len() {
        for e in std::fs::read_dir(&v[i]).unwrap().flatten() {
            if e.file_type().unwrap().is_dir() {
                v.push(e.path());
            }
        }
        i += 1;
    }
    v
}

fn runs_ok(cmd: &str, args: &[&str]) -> bool {
    Command::new(cmd)
        .args(args)
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Runs `poolside ARGS` while `root` cannot be written, whoever we are:
/// as root (CI) permission bits are ignored, so the folder is made
/// read-only by the file system itself — a read-only bind mount in a
/// private mount namespace (gone when the process ends), else the
/// immutable attribute (`chattr +i`) on every folder and file; as another
/// user the permission bits (`POOLSIDE_TEST_NO_MOUNT=1` skips the mount, to
/// try the others). Before poolside runs, creating a file in `probe` and
/// appending to any file must fail, so the read-only path is really
/// taken. Returns the output, the child's process id and how the folder
/// was made read-only.
fn poolside_read_only(root: &Path, probe: &Path, args: &[&str]) -> (Output, u32, &'static str) {
    let bin = common::bin();
    let root_s = root.to_str().unwrap();
    let probe_file = probe.join(".probe");
    let probe_s = probe_file.to_str().unwrap();
    // POOLSIDE_TEST_NO_MOUNT=1 tries the fallbacks on a machine that has both.
    if std::env::var_os("POOLSIDE_TEST_NO_MOUNT").is_none() && runs_ok("unshare", &["-m", "true"]) {
        // 97: the mount failed; 98: the folder was still writable.
        let script = "mount --bind -o ro \"$0\" \"$0\" || exit 97; \
                      if touch \"$1\" 2>/dev/null; then exit 98; fi; shift; exec \"$@\"";
        let child = Command::new("unshare")
            .args(["-m", "sh", "-c", script, root_s, probe_s, bin])
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // unshare and sh exec: the id is poolside's.
        let pid = child.id();
        let out = child.wait_with_output().unwrap();
        assert_ne!(out.status.code(), Some(98), "the bind mount was writable");
        if out.status.code() != Some(97) {
            return (
                out,
                pid,
                "a read-only bind mount (unshare -m; mount --bind -o ro)",
            );
        }
    }
    // Every folder and every file: a folder that only refuses new entries
    // still lets its files be rewritten in place, so it is not read-only.
    let dirs = dirs_under(root);
    let files: Vec<PathBuf> = dirs
        .iter()
        .flat_map(|d| std::fs::read_dir(d).unwrap().flatten())
        .filter(|e| e.file_type().unwrap().is_file())
        .map(|e| e.path())
        .collect();
    let root_user = unsafe { libc::geteuid() } == 0;
    let how = if root_user {
        let mut args = vec!["+i".to_string()];
        args.extend(dirs.iter().chain(&files).map(|d| d.display().to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert!(
            runs_ok("chattr", &args),
            "running as root with neither a private read-only bind mount nor chattr +i: \
             no way to make a folder read-only for root here"
        );
        "the immutable attribute (chattr +i)"
    } else {
        use std::os::unix::fs::PermissionsExt;
        for d in &dirs {
            std::fs::set_permissions(d, std::fs::Permissions::from_mode(0o555)).unwrap();
        }
        for f in &files {
            std::fs::set_permissions(f, std::fs::Permissions::from_mode(0o444)).unwrap();
        }
        "permission bits (chmod 555 folders, 444 files; not root)"
    };
    let writable = std::fs::write(&probe_file, b"x").is_ok()
        || files
            .iter()
            .any(|f| std::fs::OpenOptions::new().append(true).open(f).is_ok());
    let child = Command::new(bin)
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    if root_user {
        let mut args = vec!["-i".to_string()];
        args.extend(dirs.iter().chain(&files).map(|d| d.display().to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert!(runs_ok("chattr", &args));
    } else {
        use std::os::unix::fs::PermissionsExt;
        for d in &dirs {
            std::fs::set_permissions(d, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        for f in &files {
            std::fs::set_permissions(f, std::fs::Permissions::from_mode(0o644)).unwrap();
        }
    }
    assert!(!writable, "{how} left the folder writable");
    (out, pid, how)
}

#[test]
fn read_only_runs_are_inspected_and_recovered_without_writing() {
    let root = common::scratch("readonly");
    let session = root.join("2026-12-14_ro");
    let complete = common::record(&session, &["--duration", "1", "--zero-s", "0"]);
    let mut rec = common::Recorder::start(&session, &["--duration", "20", "--zero-s", "0"]);
    let cut = rec.run.clone();
    std::thread::sleep(Duration::from_millis(3000));
    rec.child.kill().unwrap(); // SIGKILL: the run stays "recording"
    rec.wait();
    assert_eq!(RunMeta::load(&cut).unwrap().status, RunStatus::Recording);
    let before = snapshot(&root);

    let (out, _, how) =
        poolside_read_only(&root, &complete, &["inspect", complete.to_str().unwrap()]);
    println!("read-only by {how}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("status        complete"), "{text}");
    assert!(text.contains("samples       1"), "{text}");

    let (out, pid, _) = poolside_read_only(&root, &cut, &["inspect", cut.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("RECOVERED in memory only"), "{text}");
    assert!(
        text.contains("is read-only, so nothing was written"),
        "{text}"
    );
    let samples = |t: &str| -> u64 {
        let l = t.lines().find(|l| l.starts_with("recovery ")).unwrap_or("");
        l.split_whitespace()
            .nth(1)
            .and_then(|n| n.parse().ok())
            .unwrap_or(0)
    };
    let in_memory = samples(&text);
    println!("read-only recovery: {in_memory} samples, nothing written");
    assert!(in_memory > 1000, "about 3 s at 1 kHz recovered: {text}");
    assert!(
        before == snapshot(&root),
        "something under the read-only folder changed"
    );
    let leftovers: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(&format!("poolside-recover-{pid}-"))
        })
        .collect();
    assert!(
        leftovers.is_empty(),
        "the scratch folder was left: {leftovers:?}"
    );

    // Writable again, the same recovery is kept in the folder.
    let (text, _) = common::ok(&["inspect", cut.to_str().unwrap()]);
    assert!(text.contains("RECOVERED now"), "{text}");
    assert_eq!(samples(&text), in_memory);
    let m = RunMeta::load(&cut).unwrap();
    assert_eq!(m.status, RunStatus::Recovered);
    assert_eq!(m.recovery.unwrap().samples, in_memory);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_session_named_dot_dot_is_refused_and_writes_nothing() {
    let root = common::scratch("session-name");
    let cwd = root.join("work");
    std::fs::create_dir_all(&cwd).unwrap();
    for (name, says) in [
        ("..", "does not end in a session name"),
        (".", "does not end in a session name"),
        ("x/..", "does not end in a session name"),
        ("bad\u{1b}[2Jname", "contains a control character"),
    ] {
        let out = Command::new(common::bin())
            .args(["record", "--simulate", "--duration", "0.2", "--zero-s", "0"])
            .args(["--athlete", "A1", "--session", name])
            .current_dir(&cwd)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name:?} was accepted");
        assert!(err.contains(says), "{name:?}: {err}");
        assert!(
            !err.contains('\u{1b}'),
            "{name:?}: the message drives the terminal"
        );
    }
    assert!(
        snapshot(&root).keys().all(|p| p == &cwd),
        "{:?}",
        snapshot(&root).keys()
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// Child mode: `POOLSIDE_TAKE_RUNS=session:athlete:count` takes `count`
/// run numbers in one session and prints them.
fn take_runs_child(spec: &str) {
    let mut p = spec.rsplitn(3, ':');
    let count: usize = p.next().unwrap().parse().unwrap();
    let athlete = p.next().unwrap();
    let session = SessionDir::open_or_create(Path::new(p.next().unwrap())).unwrap();
    let day = chrono::NaiveDate::from_ymd_opt(2026, 12, 14).unwrap();
    for _ in 0..count {
        let (_, n) = session.create_run_folder(athlete, day).unwrap();
        println!("took {n}");
    }
}

#[test]
fn run_numbers_are_distinct_and_consecutive_across_processes() {
    if let Ok(spec) = std::env::var("POOLSIDE_TAKE_RUNS") {
        return take_runs_child(&spec);
    }
    let root = common::scratch("counter");
    let session = root.join("2026-12-14_race");
    std::fs::create_dir_all(&session).unwrap();
    // Four processes, each another athlete (their folder names differ, so
    // only the lock keeps two from taking one number), 25 runs each.
    let (procs, each) = (4, 25);
    let children: Vec<_> = (0..procs)
        .map(|i| {
            Command::new(std::env::current_exe().unwrap())
                .args([
                    "--exact",
                    "run_numbers_are_distinct_and_consecutive_across_processes",
                    "--nocapture",
                    "--test-threads",
                    "1",
                ])
                .env(
                    "POOLSIDE_TAKE_RUNS",
                    format!("{}:C{i}:{each}", session.display()),
                )
                .stdout(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut numbers = Vec::new();
    for c in children {
        let out = c.wait_with_output().unwrap();
        assert!(out.status.success());
        numbers.extend(
            String::from_utf8_lossy(&out.stdout)
                .lines()
                // libtest's own "test … " may stand before the first.
                .filter_map(|l| l.rsplit_once("took ")?.1.trim().parse::<u32>().ok()),
        );
    }
    numbers.sort();
    let mut distinct = numbers.clone();
    distinct.dedup();
    println!(
        "{procs} processes × {each}: {} numbers, {} distinct, {:?}–{:?}",
        numbers.len(),
        distinct.len(),
        numbers.first(),
        numbers.last()
    );
    assert_eq!(numbers, (1..=(procs * each) as u32).collect::<Vec<_>>());
    let counter = std::fs::read_to_string(session.join(".poolside-runs.json")).unwrap();
    assert!(
        counter.contains(&format!("\"2026-December-14\": {}", procs * each)),
        "{counter}"
    );

    // The poolside binary itself: four recorders start together.
    let real = root.join("2026-12-14_rec");
    let recorders: Vec<_> = (1..=4)
        .map(|i| {
            Command::new(common::bin())
                .args(["record", "--simulate", "--duration", "0.5", "--zero-s", "0"])
                .args(["--no-camera", "--athlete", &format!("R{i}"), "--session"])
                .arg(&real)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut got = Vec::new();
    for r in recorders {
        let out = r.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let dir = stdout.lines().last().unwrap().trim().to_string();
        got.push(dir.rsplit('_').next().unwrap().parse::<u32>().unwrap());
    }
    got.sort();
    println!("4 concurrent recorders took runs {got:?}");
    assert_eq!(got, [1, 2, 3, 4]);
    // The index holds all four with absolute folders.
    let db = poolside::run::db::Database::open(&root.join("poolside.sqlite")).unwrap();
    let rows = db.runs().unwrap();
    assert_eq!(rows.len(), 4);
    assert!(rows.iter().all(|r| Path::new(&r.folder).is_absolute()));
    let _ = std::fs::remove_dir_all(&root);
}
