//! Sharded builds on a real Slurm: each test starts a one-node cluster of
//! its own on this machine (scripts/slurm/local-cluster.sh: munged,
//! slurmctld and slurmd from Debian's slurm-wlm and munge, on free ports,
//! state under a temporary directory), submits through
//! scripts/slurm/build-slabs.sh and checks the merged light field against
//! the unsharded build, byte for byte.
//!
//! Where the Slurm or munge programs are missing the tests say so and pass,
//! unless `LF_REQUIRE_SLURM` is set, as `.ci/run` sets it after installing
//! them.

#[path = "support/dirs.rs"]
mod dirs;
use dirs::assert_same_dir;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const LF: &str = env!("CARGO_BIN_EXE_lf");

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// PATH with the system directories the Slurm daemons live in.
fn path_env() -> String {
    let old = std::env::var("PATH").unwrap_or_default();
    format!("{old}:/usr/sbin:/sbin:/usr/bin")
}

fn on_path(program: &str) -> bool {
    path_env()
        .split(':')
        .any(|d| !d.is_empty() && Path::new(d).join(program).is_file())
}

/// A running one-node cluster; stopped when dropped.
struct Cluster {
    dir: tempfile::TempDir,
}

impl Cluster {
    fn start() -> Option<Cluster> {
        let required = std::env::var_os("LF_REQUIRE_SLURM").is_some();
        let missing: Vec<&str> = [
            "munged",
            "mungekey",
            "slurmctld",
            "slurmd",
            "sbatch",
            "squeue",
            "scontrol",
        ]
        .into_iter()
        .filter(|p| !on_path(p))
        .collect();
        if !missing.is_empty() {
            assert!(
                !required,
                "LF_REQUIRE_SLURM is set but {} are not installed",
                missing.join(", ")
            );
            eprintln!(
                "skipping the Slurm test: {} not installed (.ci/run installs slurm-wlm and munge)",
                missing.join(", ")
            );
            return None;
        }
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new(repo("scripts/slurm/local-cluster.sh"))
            .arg("start")
            .arg(dir.path().join("cluster"))
            .env("PATH", path_env())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "the local Slurm cluster does not start:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        Some(Cluster { dir })
    }

    fn conf(&self) -> PathBuf {
        self.dir.path().join("cluster/slurm.conf")
    }

    fn work(&self) -> &Path {
        self.dir.path()
    }

    fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.conf()).env("PATH", path_env());
        c
    }

    fn run(&self, program: impl AsRef<std::ffi::OsStr>, args: &[&str]) -> Output {
        self.command(program).args(args).output().unwrap()
    }

    /// Lines of `squeue` for jobs `ids`: "id state reason".
    fn queue(&self, ids: &[&str]) -> Vec<String> {
        let out = self.run("squeue", &["-h", "-j", &ids.join(","), "-o", "%i %T %r"]);
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(str::to_string)
            .filter(|l| !l.trim().is_empty())
            .collect()
    }

    /// Waits until `done` holds, polling; panics with the logs after `limit`.
    fn wait_for(&self, what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
        let start = Instant::now();
        while !done() {
            if start.elapsed() > limit {
                let logs = std::fs::read_dir(self.work().join("cluster/log"))
                    .map(|d| {
                        d.flatten()
                            .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
                            .collect::<Vec<_>>()
                            .join("\n")
                    })
                    .unwrap_or_default();
                let tail: String = logs
                    .chars()
                    .rev()
                    .take(4000)
                    .collect::<Vec<_>>()
                    .into_iter()
                    .rev()
                    .collect();
                panic!("timed out waiting for {what}; Slurm logs end:\n{tail}");
            }
            std::thread::sleep(Duration::from_millis(250));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(repo("scripts/slurm/local-cluster.sh"))
            .arg("stop")
            .arg(self.dir.path().join("cluster"))
            .env("PATH", path_env())
            .output();
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The build every test shards: small (`spp` sets its cost).
fn build_args(spp: &str) -> Vec<String> {
    ["--st", "4", "--uv", "16", "--spp", spp, "-q"]
        .map(String::from)
        .to_vec()
}

fn unsharded(dir: &Path, spp: &str) -> PathBuf {
    let out = dir.join("whole.lf");
    let st = Command::new(LF)
        .arg("build-slabs")
        .arg(repo("data/cornell-box.obj"))
        .args(build_args(spp))
        .arg("-o")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    out
}

/// Submits build-slabs.sh; returns its output (and the job array's id).
fn submit(c: &Cluster, out: &Path, extra: &[&str], spp: &str) -> (Output, String) {
    let mut args: Vec<String> = vec![
        s(&repo("data/cornell-box.obj")).into(),
        "-o".into(),
        s(out).into(),
        "--shards".into(),
        "4".into(),
        "--lf".into(),
        LF.into(),
        "--cpus-per-task=1".into(),
    ];
    args.extend(extra.iter().map(|x| x.to_string()));
    args.push("--".into());
    args.extend(build_args(spp));
    // One core per task, as the array asks for.
    args.extend(["--threads".into(), "1".into()]);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = c.run(repo("scripts/slurm/build-slabs.sh"), &refs);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let id = text
        .split("as job array ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .unwrap_or("")
        .to_string();
    (o, id)
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Pid of the `lf` process building shard `i` of 4 under `dir`, if running.
fn shard_pid(dir: &Path, i: u32) -> Option<String> {
    let o = Command::new("pgrep")
        .args(["-f", "--", &format!("--shard {i}/4 -o {}/shard-{i}.lfshard", s(dir))])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).lines().next().map(str::to_string)
}

#[test]
fn a_slurm_job_array_builds_the_light_field_byte_for_byte() {
    let Some(c) = Cluster::start() else { return };
    let whole = unsharded(c.work(), "2");
    let out = c.work().join("sharded.lf");
    let (o, id) = submit(&c, &out, &["--wait"], "2");
    assert!(o.status.success(), "{}", text(&o));
    assert!(!id.is_empty(), "no job id in: {}", text(&o));
    assert_same_dir(&whole, &out);
    // One log per task, each of one attempt, and the merge's.
    let shards = c.work().join("sharded.lf.shards");
    for i in 1..=4 {
        let log = std::fs::read_to_string(shards.join(format!("slurm-{id}_{i}.out"))).unwrap();
        assert!(log.contains(&format!("shard {i}/4, attempt 1")), "{log}");
    }
}

#[test]
fn a_killed_shard_is_requeued_and_an_incomplete_set_is_refused_then_completed() {
    let Some(c) = Cluster::start() else { return };
    // Long enough per shard (about two seconds) to be caught running.
    let spp = "1024";
    let whole = unsharded(c.work(), spp);
    let minute = Duration::from_secs(90);

    // 1. Shard 2's program is killed mid-run (as the OOM killer would):
    // the task requeues itself through Slurm, runs again, and the merge
    // that waited on the array produces the same light field.
    let out = c.work().join("retried.lf");
    let shards = c.work().join("retried.lf.shards");
    let (o, id) = submit(&c, &out, &[], spp);
    assert!(o.status.success(), "{}", text(&o));
    let mut pid = None;
    c.wait_for("shard 2 to start", minute, || {
        pid = shard_pid(&shards, 2);
        pid.is_some()
    });
    assert!(Command::new("kill")
        .args(["-KILL", pid.as_deref().unwrap()])
        .status()
        .unwrap()
        .success());
    // Slurm holds a requeued job for a while before it is eligible again;
    // an administrator may release it at once, as this test does.
    let task = format!("{id}_2");
    c.wait_for("shard 2 to be requeued", minute, || {
        c.queue(&[&task]).iter().any(|l| l.contains("PENDING"))
    });
    let rel = c.run("scontrol", &["update", &format!("JobId={task}"), "StartTime=now"]);
    assert!(rel.status.success(), "{}", text(&rel));
    c.wait_for("the merged light field", minute * 2, || {
        out.join("manifest.json").is_file() && c.queue(&[&id]).is_empty()
    });
    assert_same_dir(&whole, &out);
    let log = std::fs::read_to_string(shards.join(format!("slurm-{id}_2.out"))).unwrap();
    assert!(log.contains("killed by signal 9; requeueing it"), "{log}");
    assert!(log.contains("shard 2/4, attempt 2"), "{log}");

    // 2. Shard 3 is cancelled: no retry, the merge job is dropped (its
    // dependency can never be met), nothing is written; `lf merge` names
    // the missing shard; resubmitting only it completes the light field.
    let out = c.work().join("cancelled.lf");
    let shards = c.work().join("cancelled.lf.shards");
    let (o, id) = submit(&c, &out, &[], spp);
    assert!(o.status.success(), "{}", text(&o));
    c.wait_for("shard 3 to start", minute, || shard_pid(&shards, 3).is_some());
    let cancel = c.run("scancel", &[&format!("{id}_3")]);
    assert!(cancel.status.success(), "{}", text(&cancel));
    c.wait_for("the array and its merge to leave the queue", minute * 2, || {
        c.queue(&[&id]).is_empty() && {
            let all = c.run("squeue", &["-h", "-o", "%i"]);
            String::from_utf8_lossy(&all.stdout).trim().is_empty()
        }
    });
    assert!(!out.exists(), "a merge ran on an incomplete set");
    assert!(!shards.join("shard-3.lfshard").exists());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&shards)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "lfshard"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 3);
    let m = Command::new(LF)
        .arg("merge")
        .args(&files)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!m.status.success());
    assert!(text(&m).contains("missing shard 3/4"), "{}", text(&m));
    assert!(!out.exists());
    let (o, _) = submit(&c, &out, &["--only", "3", "--wait"], spp);
    assert!(o.status.success(), "{}", text(&o));
    assert_same_dir(&whole, &out);
}
