//! Shared helpers for the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_poolside")
}

/// A fresh folder under the system temp dir, unique per test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("poolside-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn poolside(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .output()
        .expect("run poolside")
}

pub fn ok(args: &[&str]) -> (String, String) {
    let out = poolside(args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        out.status.success(),
        "poolside {args:?} failed\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    (stdout, stderr)
}

/// The run folder is the last line of `record`'s stdout.
pub fn record(session: &Path, extra: &[&str]) -> PathBuf {
    record_with_stderr(session, extra).0
}

/// [`record`], with what it said on stderr (progress, warnings).
pub fn record_with_stderr(session: &Path, extra: &[&str]) -> (PathBuf, String) {
    let mut args = vec![
        "record",
        "--simulate",
        "--session",
        session.to_str().unwrap(),
        "--athlete",
        "A1",
    ];
    args.extend_from_slice(extra);
    let (stdout, stderr) = ok(&args);
    let run = PathBuf::from(stdout.lines().last().expect("a run folder").trim());
    (run, stderr)
}

/// A `poolside record --simulate` running as a child process (for real
/// signals), once it has announced its run folder on stderr. The rest of
/// its stderr is drained on a thread so the child never blocks on it.
pub struct Recorder {
    pub child: std::process::Child,
    pub run: PathBuf,
    stderr: Option<std::thread::JoinHandle<String>>,
}

impl Recorder {
    pub fn start(session: &Path, extra: &[&str]) -> Self {
        use std::io::BufRead as _;
        let mut child = Command::new(bin())
            .args(["record", "--simulate", "--athlete", "A1", "--session"])
            .arg(session)
            .args(extra)
            .stderr(std::process::Stdio::piped())
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
        let mut line = String::new();
        let run = loop {
            line.clear();
            assert!(
                err.read_line(&mut line).unwrap() > 0,
                "the recorder ended without announcing its run folder"
            );
            if let Some(p) = line.trim().strip_prefix("recording: ") {
                break PathBuf::from(p);
            }
        };
        let stderr = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut err, &mut s);
            s
        });
        Self {
            child,
            run,
            stderr: Some(stderr),
        }
    }

    /// Waits for the child; its exit status and the rest of its stderr.
    pub fn wait(mut self) -> (std::process::ExitStatus, String) {
        let status = self.child.wait().unwrap();
        let err = self
            .stderr
            .take()
            .map(|h| h.join().unwrap_or_default())
            .unwrap_or_default();
        (status, err)
    }
}

/// Whether ffprobe (from ffmpeg) is there to check the file in a standard
/// tool. Absent, the check is skipped and said so, except in CI (`CI` set),
/// where `.ci/run` installs it and its absence is a failure.
pub fn have_ffprobe(test: &str) -> bool {
    let found = std::process::Command::new("ffprobe")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert!(
            std::env::var_os("CI").is_none(),
            "ffprobe is missing in CI: .ci/run installs ffmpeg"
        );
        // Straight to stderr: the test harness captures `eprintln!`.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "skipped: {test}: its ffprobe check needs ffmpeg (apt-get install ffmpeg)"
        );
    }
    found
}
