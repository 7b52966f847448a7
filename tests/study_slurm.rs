//! Issue 16's acceptance: "The Slurm path runs a 4-shard study to the same
//! merged result as the local run". A real single-node Slurm (Debian's
//! `slurm-wlm` and `munge`), configured and started by this test as plain
//! processes (no systemd in a container: `munged -F`, `slurmctld -D`,
//! `slurmd -D`, each on its own socket, ports and state folder, so nothing
//! of a machine's own Slurm is touched), runs `slurm/study.sbatch` as a
//! 4-task array and `slurm/merge.sbatch` after it with
//! `--dependency=afterok:`; the merged `evaluations.csv` must be byte for
//! byte the local run's (it holds no wall times). Skipped, saying why,
//! where Slurm is not installed and cannot be (not root, no apt-get, no
//! network).

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const TOOLS: [&str; 6] = ["munged", "slurmctld", "slurmd", "sbatch", "sinfo", "squeue"];

fn find_tool(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(
            [
                "/usr/sbin",
                "/usr/bin",
                "/sbin",
                "/usr/local/sbin",
                "/usr/local/bin",
            ]
            .map(PathBuf::from),
        )
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// Slurm's tools, installed with apt-get if missing and we may.
fn slurm_tools() -> Result<(), String> {
    if TOOLS.iter().all(|t| find_tool(t).is_some()) {
        return Ok(());
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("slurm-wlm and munge are not installed and this test is not root (apt-get install slurm-wlm munge)".into());
    }
    if find_tool("apt-get").is_none() {
        return Err("slurm-wlm and munge are not installed and there is no apt-get".into());
    }
    eprintln!("installing slurm-wlm and munge (apt-get; may take minutes) …");
    let install = || {
        Command::new("apt-get")
            .args(["install", "-y", "-qq", "slurm-wlm", "munge"])
            .env("DEBIAN_FRONTEND", "noninteractive")
            .stdout(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if !install() {
        let _ = Command::new("apt-get").args(["update", "-qq"]).status();
        if !install() {
            return Err(
                "apt-get install slurm-wlm munge failed (no network or no package source?)".into(),
            );
        }
    }
    match TOOLS.iter().find(|t| find_tool(t).is_none()) {
        Some(t) => Err(format!(
            "{t} is missing after installing slurm-wlm and munge"
        )),
        None => Ok(()),
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The daemons this test started, stopped (by their own pids) when it
/// ends, also on a failure.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<(String, Child)>,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for (name, c) in self.daemons.iter_mut().rev() {
            let _ = c.kill();
            let _ = c.wait();
            eprintln!("stopped {name}");
        }
    }
}

impl Cluster {
    fn slurm(&self, tool: &str) -> Command {
        let mut c = Command::new(find_tool(tool).unwrap());
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn start(&mut self, name: &str, args: &[&str]) {
        let log = std::fs::File::create(self.dir.join(format!("{name}.out"))).unwrap();
        let child = Command::new(find_tool(name).unwrap())
            .args(args)
            .env("SLURM_CONF", &self.conf)
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        self.daemons.push((name.into(), child));
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        for f in [
            "munged.out",
            "slurmctld.out",
            "slurmd.out",
            "slurmctld.log",
            "slurmd.log",
        ] {
            if let Ok(t) = std::fs::read_to_string(self.dir.join(f)) {
                let tail: Vec<&str> = t.lines().rev().take(30).collect();
                s.push_str(&format!(
                    "--- {f}\n{}\n",
                    tail.into_iter().rev().collect::<Vec<_>>().join("\n")
                ));
            }
        }
        s
    }

    /// A one-node cluster in `dir`: munge, the controller, the node.
    fn up(dir: &Path) -> Result<Cluster, String> {
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| {
                h.trim()
                    .split('.')
                    .next()
                    .unwrap_or("localhost")
                    .to_string()
            })
            .unwrap_or_else(|_| "localhost".into());
        let munge = dir.join("munge");
        for d in [&munge, &dir.join("state"), &dir.join("spool")] {
            std::fs::create_dir_all(d).unwrap();
        }
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&munge, std::fs::Permissions::from_mode(0o700)).unwrap();
        let key = munge.join("munge.key");
        let mut bytes = vec![0u8; 1024];
        use std::io::Read;
        std::fs::File::open("/dev/urandom")
            .unwrap()
            .read_exact(&mut bytes)
            .unwrap();
        std::fs::write(&key, &bytes).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
        let socket = munge.join("munge.socket");
        let d = dir.display();
        let conf = dir.join("slurm.conf");
        std::fs::write(
            &conf,
            format!(
                "ClusterName=poolsidetest\n\
                 SlurmctldHost={host}(127.0.0.1)\n\
                 SlurmUser=root\nSlurmdUser=root\n\
                 SlurmctldPort={}\nSlurmdPort={}\n\
                 AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket={}\n\
                 StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
                 SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
                 SlurmctldLogFile={d}/slurmctld.log\nSlurmdLogFile={d}/slurmd.log\n\
                 ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
                 SelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n\
                 SchedulerType=sched/backfill\nJobAcctGatherType=jobacct_gather/none\n\
                 AccountingStorageType=accounting_storage/none\nMpiDefault=none\n\
                 ReturnToService=2\n\
                 NodeName={host} NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN\n\
                 PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
                free_port(),
                free_port(),
                socket.display()
            ),
        )
        .unwrap();
        let mut c = Cluster {
            dir: dir.to_path_buf(),
            conf: conf.clone(),
            daemons: Vec::new(),
        };
        let (s, k) = (socket.display().to_string(), key.display().to_string());
        let (ml, mp, ms) = (
            munge.join("munged.log").display().to_string(),
            munge.join("munged.pid").display().to_string(),
            munge.join("munged.seed").display().to_string(),
        );
        // -f: the temp folder's parents are writable by others (/tmp).
        c.start(
            "munged",
            &[
                "-F",
                "-f",
                "-S",
                &s,
                &format!("--key-file={k}"),
                &format!("--log-file={ml}"),
                &format!("--pid-file={mp}"),
                &format!("--seed-file={ms}"),
            ],
        );
        wait_for(Duration::from_secs(20), || socket.exists())
            .map_err(|_| format!("munged did not start\n{}", c.logs()))?;
        let cf = conf.display().to_string();
        c.start("slurmctld", &["-D", "-f", &cf]);
        std::thread::sleep(Duration::from_secs(1));
        c.start("slurmd", &["-D", "-f", &cf]);
        let idle = wait_for(Duration::from_secs(60), || {
            c.slurm("sinfo")
                .args(["-h", "-o", "%T"])
                .output()
                .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        idle.map_err(|_| format!("the node did not come up idle\n{}", c.logs()))?;
        Ok(c)
    }
}

fn wait_for(limit: Duration, mut ok: impl FnMut() -> bool) -> Result<(), ()> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if ok() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    Err(())
}

fn poolside(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_poolside"))
        .args(args)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "poolside {}: {text}", args.join(" "));
    text
}

#[test]
fn a_four_shard_slurm_study_merges_to_the_local_result() {
    if let Err(why) = slurm_tools() {
        println!("skipped: {why}");
        eprintln!("skipped: {why}");
        return;
    }
    let root = std::env::temp_dir().join(format!("poolside-study-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let cluster = match Cluster::up(&root.join("cluster")) {
        Ok(c) => c,
        Err(why) => panic!("Slurm is installed but would not start here: {why}"),
    };
    // 2 × 2 × 2 = 8 evaluations, 2 per shard.
    let grid = [
        "--virtual",
        "t1",
        "--kicks",
        "3",
        "--seed",
        "5",
        "--strength-scale",
        "0.8,1.25",
        "--cutoff-per-kick",
        "2.5,3.5",
        "--rho",
        "998,1025",
    ];
    let (local, sharded) = (root.join("local"), root.join("slurm"));
    let (ls, ss) = (local.display().to_string(), sharded.display().to_string());
    let mut args = vec!["study", "sweep", "--out", ls.as_str(), "--threads", "2"];
    args.extend(grid);
    poolside(&args);
    let mut args = vec![
        "study",
        "sweep",
        "--out",
        ss.as_str(),
        "--slurm",
        "--shards",
        "4",
        "--cpus-per-task",
        "1",
        "--time",
        "00:20:00",
        "--partition",
        "debug",
    ];
    args.extend(grid);
    let printed = poolside(&args);
    assert!(printed.contains("--dependency=afterok:"), "{printed}");

    let sbatch = |extra: &[String]| {
        let out = cluster
            .slurm("sbatch")
            .arg("--parsable")
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "sbatch {extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap()
            .to_string()
    };
    let array = sbatch(&[format!("{ss}/slurm/study.sbatch")]);
    let merge = sbatch(&[
        format!("--dependency=afterok:{array}"),
        format!("{ss}/slurm/merge.sbatch"),
    ]);
    eprintln!("array job {array}, merge job {merge}");
    // Debug-profile solves on two cores: minutes at most.
    let limit = Duration::from_secs(1200);
    let t0 = Instant::now();
    loop {
        let q = cluster
            .slurm("squeue")
            .args(["-h", "-o", "%i %T %r"])
            .output()
            .unwrap();
        let q = String::from_utf8_lossy(&q.stdout).to_string();
        if q.trim().is_empty() {
            break;
        }
        let shard_logs: String = (0..4)
            .map(|i| {
                std::fs::read_to_string(sharded.join(format!("slurm/shard-{i}.out")))
                    .unwrap_or_default()
            })
            .collect();
        assert!(
            !q.contains("DependencyNeverSatisfied"),
            "a shard failed:\n{q}\n{shard_logs}\n{}",
            cluster.logs()
        );
        assert!(
            t0.elapsed() < limit,
            "the jobs did not finish in {limit:?}:\n{q}\n{shard_logs}\n{}",
            cluster.logs()
        );
        std::thread::sleep(Duration::from_secs(2));
    }
    eprintln!(
        "array and merge done in {:.0} s",
        t0.elapsed().as_secs_f64()
    );
    let merge_log = std::fs::read_to_string(sharded.join("slurm/merge.out")).unwrap_or_default();
    for i in 0..4 {
        let rec = sharded.join(format!("shards/{i}-of-4.json"));
        assert!(
            rec.exists(),
            "shard {i} left no record\n{merge_log}\n{}",
            cluster.logs()
        );
        let log = std::fs::read_to_string(sharded.join(format!("slurm/shard-{i}.out"))).unwrap();
        assert!(
            log.contains("2 evaluations here (0 failed)"),
            "shard {i}:\n{log}"
        );
    }
    assert!(
        merge_log.contains("0 evaluations here"),
        "the merge re-ran evaluations:\n{merge_log}"
    );
    let read = |d: &Path| {
        std::fs::read_to_string(d.join("evaluations.csv"))
            .unwrap_or_else(|e| panic!("{}: {e}\n{merge_log}", d.display()))
    };
    let (a, b) = (read(&local), read(&sharded));
    assert_eq!(a.lines().count(), 9, "{a}");
    assert_eq!(a, b, "the merged table differs from the local one");
    drop(cluster);
    let _ = std::fs::remove_dir_all(&root);
}
