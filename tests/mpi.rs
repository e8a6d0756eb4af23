//! The communication layer under a real `mpirun` (feature `mpi`; OpenMPI from
//! scripts/setup.sh). Each outer test starts `mpirun --oversubscribe -n K` on
//! this very test binary, filtered to one `#[ignore]`d inner test that only
//! runs with `QSD_MPI_INNER` set, and judges the job by its exit: an assertion
//! that fails on any rank fails the job. Then `qsd train` itself across ranks:
//! the same archive on 1, 2 and 4 ranks (the archive methods' too), the
//! errors, kill -9 and resume.
#![cfg(feature = "mpi")]

#[path = "common/reference.rs"]
mod reference;

use qsd::comm::{tensors, Comm, CommError, Split};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// `mpirun --oversubscribe -n K` with OpenMPI's switches for root (CI runs as root).
fn mpirun_command(k: usize) -> Command {
    let mut c = Command::new("mpirun");
    c.args(["--oversubscribe", "-n", &k.to_string()])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .stdin(Stdio::null());
    c
}

/// Runs `cmd`; its exit status (None: killed after `limit`) and everything
/// it printed.
fn run(mut cmd: Command, limit: Duration) -> (Option<ExitStatus>, String) {
    let log = tempfile::NamedTempFile::new().unwrap();
    let mut child = cmd
        .stdout(log.reopen().unwrap())
        .stderr(log.reopen().unwrap())
        .spawn()
        .expect("mpirun (OpenMPI) is not installed: run scripts/setup.sh");
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    (
        status,
        std::fs::read_to_string(log.path()).unwrap_or_default(),
    )
}

/// Runs the inner test `inner` of this binary on `k` ranks.
fn mpirun(k: usize, inner: &str, limit: Duration) -> (Option<ExitStatus>, String) {
    let mut c = mpirun_command(k);
    c.arg(std::env::current_exe().unwrap())
        .args([
            inner,
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("QSD_MPI_INNER", "1");
    run(c, limit)
}

fn inner() -> Option<Comm> {
    std::env::var_os("QSD_MPI_INNER").map(|_| Comm::from_env().unwrap())
}

const LIMIT: Duration = Duration::from_secs(120);

#[test]
fn exchanges_give_every_rank_the_same_agent_ordered_values() {
    for k in [2, 4] {
        let (status, log) = mpirun(k, "inner_exchanges", LIMIT);
        assert!(status.is_some_and(|s| s.success()), "{k} ranks:\n{log}");
        assert_eq!(log.matches("exchanges ok").count(), k, "{log}");
    }
}

#[test]
#[ignore = "runs under mpirun (exchanges_give_every_rank_the_same_agent_ordered_values)"]
fn inner_exchanges() {
    let Some(comm) = inner() else { return };
    let (r, k) = (comm.rank(), comm.size());
    let n = 7;
    let split = Split::new(n, k).unwrap();
    // Rows of different lengths, with values whose bits must survive.
    let row = |j: usize| -> Vec<f64> {
        (0..j % 3 + 1)
            .map(|i| (j * 10 + i) as f64 + 0.1 + f64::EPSILON * j as f64)
            .collect()
    };
    let local: Vec<Vec<f64>> = split.agents(r).map(row).collect();
    let all = comm.all_gather_rows(&split, &local).unwrap();
    assert_eq!(all, (0..n).map(row).collect::<Vec<_>>());

    // A frozen agent's named tensors from the last rank to everyone.
    let dev = candle_core::Device::Cpu;
    let w = candle_core::Tensor::new(&[[0.25f32, -1.0], [3.5, 1e-30]], &dev).unwrap();
    let root = k - 1;
    let sent = if r == root {
        tensors::to_bytes(&[("pi.w".into(), w.clone())], "best").unwrap()
    } else {
        vec![]
    };
    let (got, note) = tensors::from_bytes(&comm.broadcast_bytes(root, sent).unwrap()).unwrap();
    assert_eq!(note, "best");
    assert_eq!(
        got["pi.w"].to_vec2::<f32>().unwrap(),
        w.to_vec2::<f32>().unwrap()
    );

    // A PBT copy from rank 0 to the last rank; the others take no part.
    let payload = (r == 0).then(|| b"top agent".to_vec());
    let recv = comm.transfer_bytes(0, root, payload).unwrap();
    assert_eq!(recv, (r == root).then(|| b"top agent".to_vec()));

    // Per-rank bytes of different lengths gathered to rank 0 in rank order.
    let mine = vec![r as u8; r + 1];
    match comm.gather_bytes(mine).unwrap() {
        Some(all) => {
            assert_eq!(r, 0);
            let want: Vec<Vec<u8>> = (0..k).map(|q| vec![q as u8; q + 1]).collect();
            assert_eq!(all, want);
        }
        None => assert_ne!(r, 0),
    }

    // The start-up check: the same answer on every rank, naming the rank.
    comm.check_same("config", b"seed: 1").unwrap();
    let odd = if r == root {
        &b"seed: 2"[..]
    } else {
        b"seed: 1"
    };
    assert_eq!(
        comm.check_same("config", odd).unwrap_err(),
        CommError::Mismatch {
            rank: root,
            what: "config".into()
        }
    );
    comm.barrier();
    assert!(comm.bytes_exchanged() > 0);
    println!("rank {r}: exchanges ok");
}

#[test]
fn a_rank_killed_with_sigkill_ends_the_job() {
    let (status, log) = mpirun(2, "inner_sigkill", LIMIT);
    let status = status.unwrap_or_else(|| panic!("the job hung after a kill -9:\n{log}"));
    assert!(!status.success(), "{log}");
    assert!(!log.contains("survived"), "{log}");
}

#[test]
#[ignore = "runs under mpirun (a_rank_killed_with_sigkill_ends_the_job)"]
fn inner_sigkill() {
    let Some(comm) = inner() else { return };
    comm.barrier();
    if comm.rank() == 1 {
        let pid = std::process::id().to_string();
        let _ = Command::new("kill").args(["-9", &pid]).status();
        std::thread::sleep(Duration::from_secs(30));
    }
    // Rank 0 waits for a rank that is gone: MPI must end the job.
    let split = Split::new(2, comm.size()).unwrap();
    let _ = comm.all_gather_rows(&split, &[vec![comm.rank() as f64]]);
    comm.barrier();
    println!("rank {} survived", comm.rank());
}

#[test]
fn an_abort_on_one_rank_ends_the_others_with_its_code() {
    let (status, log) = mpirun(4, "inner_abort", LIMIT);
    let status = status.unwrap_or_else(|| panic!("the job hung after an abort:\n{log}"));
    assert_eq!(status.code(), Some(3), "{log}");
    assert!(!log.contains("survived"), "{log}");
}

#[test]
#[ignore = "runs under mpirun (an_abort_on_one_rank_ends_the_others_with_its_code)"]
fn inner_abort() {
    let Some(comm) = inner() else { return };
    if comm.rank() == 2 {
        comm.abort(3);
    }
    comm.barrier();
    println!("rank {} survived", comm.rank());
}

// --- qsd train across ranks ------------------------------------------------

const QSD: &str = env!("CARGO_BIN_EXE_qsd");

/// A tiny run of `n` agents named `run` under `dir/runs`; `extra` lines are
/// appended. Returns the config's path.
fn train_config(dir: &Path, method: &str, n: usize, extra: &str) -> PathBuf {
    std::fs::write(
        dir.join("t.bd"),
        "env testbed/tunnel\nbd direction = count(action has RIGHT) / len\nbd row = mean(y) / 4\n",
    )
    .unwrap();
    let path = dir.join(format!("{method}.yaml"));
    std::fs::write(
        &path,
        format!(
            "env: {{ id: testbed/tunnel, num_envs: 2 }}
bd: t.bd
diversity: {{ measure: mean_pairwise }}
method: {method}
population: {n}
total_steps: 768
seed: 5
threads: 1
name: run
out_dir: {out}
ppo: {{ rollout_steps: 64, minibatch_size: 64, update_epochs: 2, learning_rate: 0.001 }}
network: {{ hidden: [8] }}
lambda: {{ lambda0: 0.5, t0: 1000 }}
pbt: {{ interval: 128 }}
archive: {{ every: 256, eval_episodes: 1 }}
{extra}",
            out = dir.join("runs").display()
        ),
    )
    .unwrap();
    path
}

/// `qsd train ARGS --quiet` on `k` ranks (0: a plain process, no mpirun).
fn qsd_train(k: usize, args: &[&std::ffi::OsStr]) -> Command {
    let mut c = if k == 0 {
        Command::new(QSD)
    } else {
        let mut c = mpirun_command(k);
        c.arg(QSD);
        c
    };
    c.arg("train").args(args).arg("--quiet");
    c
}

fn run_dir(dir: &Path) -> PathBuf {
    dir.join("runs").join("run")
}

/// The archive's bytes and the bytes of every checkpoint it references.
fn archive_and_checkpoints(rd: &Path) -> (Vec<u8>, Vec<Vec<u8>>) {
    let archive = std::fs::read(rd.join("archive.jsonl")).unwrap();
    let ckpts = qsd::score::read(&rd.join("archive.jsonl"))
        .unwrap()
        .records
        .iter()
        .map(|r| std::fs::read(rd.join(r.checkpoint.as_ref().unwrap())).unwrap())
        .collect();
    (archive, ckpts)
}

fn metrics(rd: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(rd.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn the_archive_is_byte_identical_on_1_2_and_4_ranks() {
    for (method, extra) in [
        ("qsd-pbt", "guidance: { weight: 1.0, below: 0.99 }\n"),
        ("pbt", ""),
        ("dvd", "dvd: { probe_states: 64 }\n"),
    ] {
        let mut runs = Vec::new();
        for k in [0, 2, 4] {
            let d = tempfile::tempdir().unwrap();
            let cfg = train_config(d.path(), method, 4, extra);
            let (status, log) = run(qsd_train(k, &[cfg.as_os_str()]), LIMIT);
            assert!(
                status.is_some_and(|s| s.success()),
                "{method} on {k} ranks:\n{log}"
            );
            let rd = run_dir(d.path());
            let m = metrics(&rd);
            // The cross-agent parts ran: guided agents, PBT copies, DvD's
            // push on the gathered probes and embeddings.
            let crossed = if method == "pbt" {
                m.iter()
                    .filter(|v| !v["exploit"].as_array().unwrap().is_empty())
                    .count()
            } else if method == "dvd" {
                m.iter()
                    .filter(|v| v["dvd"]["log_det"].as_f64().is_some())
                    .count()
            } else {
                m.iter()
                    .flat_map(|v| v["losses"].as_array().unwrap().clone())
                    .filter(|l| l["guidance"].as_f64().unwrap_or(0.0) > 0.0)
                    .count()
            };
            assert!(crossed > 0, "{method} on {k} ranks: {m:?}");
            assert_eq!(m.len(), 6, "{method} on {k} ranks");
            runs.push((k, archive_and_checkpoints(&rd)));
        }
        let (_, (first, first_ck)) = &runs[0];
        // 3 archive points × 4 agents.
        assert_eq!(first_ck.len(), 12);
        for (k, (a, ck)) in &runs[1..] {
            assert!(
                a == first,
                "{method}: archive.jsonl on {k} ranks differs from one process:\n{}\n---\n{}",
                String::from_utf8_lossy(a),
                String::from_utf8_lossy(first)
            );
            assert!(ck == first_ck, "{method}: checkpoints on {k} ranks differ");
        }
    }
}

#[test]
fn more_ranks_than_agents_is_an_error_before_training() {
    let d = tempfile::tempdir().unwrap();
    let cfg = train_config(d.path(), "qsd-pbt", 3, "");
    let (status, log) = run(qsd_train(4, &[cfg.as_os_str()]), LIMIT);
    assert!(status.is_some_and(|s| !s.success()), "{log}");
    assert!(log.contains("4 ranks for a population of 3"), "{log}");
    // Said once (rank 0), and nothing was started.
    assert_eq!(
        log.matches("4 ranks for a population of 3").count(),
        1,
        "{log}"
    );
    assert!(!run_dir(d.path()).exists());
}

/// The archive methods on `archive_config`'s 6 agents: (method, its
/// settings, its generation counter after 6 rounds). EDO-CS, 2 clusters of
/// 3 workers: on 2 ranks each rank plays one group, on 4 ranks (2, 2, 1
/// and 1 agents) both groups cross ranks; its first round only loads
/// generation 0. QD-PG: 3 offspring along each shared critic, which every
/// rank trains on every offspring's steps.
const ARCHIVE_METHODS: [(&str, &str, u64); 2] = [
    ("edo-cs", "edo_cs: { clusters: 2, sigma: 0.05 }\n", 5),
    (
        "qd-pg",
        "qd_pg: { critic_steps: 4, pg_steps: 3, descriptor_capacity: 200 }\n",
        6,
    ),
];

/// The archive methods across ranks: each rank plays and evaluates its
/// own workers and every rank runs the method's step on everyone's
/// evaluations (and, for QD-PG, steps), so 2 and 4 ranks write what one
/// process writes — archive, metrics (every rank's evaluation env steps
/// counted) and checkpoints.
#[test]
fn archive_methods_on_2_and_4_ranks_write_what_one_process_writes() {
    for (method, settings, generations) in ARCHIVE_METHODS {
        let one = tempfile::tempdir().unwrap();
        let cfg = archive_config(one.path(), method, settings, 300);
        let (status, log) = run(qsd_train(0, &[cfg.as_os_str()]), LIMIT);
        assert!(
            status.is_some_and(|s| s.success()),
            "{method}, one process:\n{log}"
        );
        let m = metrics(&run_dir(one.path()));
        assert_eq!(m.len(), 6, "{method}: one line per round");
        let key = method.replace('-', "_");
        assert_eq!(m[5][&key]["generation"], generations, "{}", m[5]);
        // Every agent of every rank: 6 agents × one 50-step episode in each of
        // the 6 archive points, the last line's own included.
        assert_eq!(m[5]["eval_env_steps"], 6 * 6 * 50, "{}", m[5]);
        for k in [2, 4] {
            let d = tempfile::tempdir().unwrap();
            let cfg = archive_config(d.path(), method, settings, 300);
            let (status, log) = run(qsd_train(k, &[cfg.as_os_str()]), LIMIT);
            assert!(
                status.is_some_and(|s| s.success()),
                "{method}, {k} ranks:\n{log}"
            );
            reference::compare_runs(
                &run_dir(one.path()),
                &run_dir(d.path()),
                &format!("{method} on {k} ranks against one process"),
            );
        }
    }
}

/// Resumes the killed run directory `rd` of `cfg` on 4 ranks, and a copy
/// of it (made first, beside `rd`) on one process; returns the copy.
fn resume_on_4_ranks_and_a_copy_on_one(cfg: &Path, rd: &Path, what: &str) -> PathBuf {
    let copy = rd.with_file_name("copy");
    assert!(Command::new("cp")
        .arg("-r")
        .arg(rd)
        .arg(&copy)
        .status()
        .unwrap()
        .success());
    for (k, dir) in [(4, rd), (0, copy.as_path())] {
        let args = [cfg.as_os_str(), "--resume".as_ref(), dir.as_os_str()];
        let (status, log) = run(qsd_train(k, &args), LIMIT);
        assert!(
            status.is_some_and(|s| s.success()),
            "{what}: resume on {k} ranks:\n{log}"
        );
    }
    copy
}

/// An archive method killed on 2 ranks resumes on 4 ranks and on one
/// process, and both end as the run never killed: what every rank holds
/// (EDO-CS's parents, read back from the resumed agents wherever they are
/// played; QD-PG's learner and elites, in the resume point) is the same
/// whatever the layout.
#[test]
fn archive_methods_killed_on_2_ranks_resume_on_4_and_on_one_process() {
    for (method, settings, _) in ARCHIVE_METHODS {
        let d = tempfile::tempdir().unwrap();
        let cfg = archive_config(d.path(), method, settings, 2000);
        let rd = run_dir(d.path());
        assert!(!kill_at_first_resume_point(&cfg, &rd).success());
        let copy = resume_on_4_ranks_and_a_copy_on_one(&cfg, &rd, method);
        let whole = tempfile::tempdir().unwrap();
        let wcfg = archive_config(whole.path(), method, settings, 2000);
        let (status, log) = run(qsd_train(0, &[wcfg.as_os_str()]), LIMIT);
        assert!(
            status.is_some_and(|s| s.success()),
            "{method}, uninterrupted:\n{log}"
        );
        assert_eq!(metrics(&rd).len(), 40, "{method}: 40 rounds");
        for (dir, what) in [
            (&rd, "resumed on 4 ranks"),
            (&copy, "resumed on one process"),
        ] {
            reference::compare_runs(
                &run_dir(whole.path()),
                dir,
                &format!("{method} killed on 2 ranks, {what}"),
            );
        }
    }
}

#[test]
fn ranks_started_with_different_configs_are_named() {
    let d = tempfile::tempdir().unwrap();
    let a = train_config(d.path(), "qsd-pbt", 4, "");
    let b = d.path().join("other.yaml");
    let text = std::fs::read_to_string(&a)
        .unwrap()
        .replace("seed: 5", "seed: 6");
    std::fs::write(&b, text).unwrap();
    // MPMD: rank 0 and rank 1 read a.yaml, rank 2 reads b.yaml.
    let mut c = mpirun_command(2);
    c.args([QSD, "train"]).arg(&a).arg("--quiet");
    c.args([":", "-n", "1", QSD, "train"])
        .arg(&b)
        .arg("--quiet");
    let (status, log) = run(c, LIMIT);
    assert!(status.is_some_and(|s| !s.success()), "{log}");
    assert!(
        log.contains("rank 2 was started with a different config than rank 0"),
        "{log}"
    );
    assert!(!run_dir(d.path()).join("archive.jsonl").exists());
}

#[test]
fn an_unwritable_run_directory_ends_every_rank() {
    let d = tempfile::tempdir().unwrap();
    let cfg = train_config(d.path(), "pbt", 4, "");
    // `runs` is a file: rank 0 cannot make the run directory.
    std::fs::write(d.path().join("runs"), "not a directory").unwrap();
    let (status, log) = run(qsd_train(2, &[cfg.as_os_str()]), LIMIT);
    let status = status.unwrap_or_else(|| panic!("a rank hung:\n{log}"));
    assert!(!status.success(), "{log}");
    assert!(log.contains("error (rank 0 of 2)"), "{log}");
    assert!(log.contains("runs"), "{log}");
    assert_eq!(
        std::fs::read_to_string(d.path().join("runs")).unwrap(),
        "not a directory"
    );
}

/// The ranks of the job `mpirun` (pid) started: its children named qsd.
fn ranks_of(mpirun: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let Some((name, rest)) = stat.split_once(") ") else {
            continue;
        };
        let ppid = rest
            .split_whitespace()
            .nth(1)
            .and_then(|p| p.parse::<u32>().ok());
        if name.ends_with("(qsd") && ppid == Some(mpirun) {
            out.push(pid);
        }
    }
    out
}

#[test]
fn a_killed_rank_ends_the_job_and_the_run_resumes_on_other_layouts() {
    let d = tempfile::tempdir().unwrap();
    let cfg = train_config(d.path(), "qsd-pbt", 4, "");
    // 30 updates: the kill lands well before the end; 100-step episodes, so
    // the resume point cuts them mid-way.
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("total_steps: 768", "total_steps: 3840")
        .replace("num_envs: 2 }", "num_envs: 2, max_episode_steps: 100 }");
    std::fs::write(&cfg, text).unwrap();
    let rd = run_dir(d.path());
    let status = kill_at_first_resume_point(&cfg, &rd);
    assert!(!status.success());
    let before = qsd::score::read(&rd.join("archive.jsonl"))
        .unwrap()
        .records
        .len();
    assert!(before < 4 * 15, "the kill came after the end");
    // The same killed state resumed on 4 ranks and, in a copy, on one process.
    let copy = resume_on_4_ranks_and_a_copy_on_one(&cfg, &rd, "td3");
    let (a, ack) = archive_and_checkpoints(&rd);
    let (b, bck) = archive_and_checkpoints(&copy);
    assert_eq!(ack.len(), 4 * 15);
    assert!(
        a == b && ack == bck,
        "resumed on 4 ranks and on one process differ"
    );
    // And both equal the run never killed (issue 26: the envs, encoders and
    // partial returns of every rank's agents are in the resume point).
    let whole = tempfile::tempdir().unwrap();
    let wcfg = train_config(whole.path(), "qsd-pbt", 4, "");
    let text = std::fs::read_to_string(&wcfg)
        .unwrap()
        .replace("total_steps: 768", "total_steps: 3840")
        .replace("num_envs: 2 }", "num_envs: 2, max_episode_steps: 100 }");
    std::fs::write(&wcfg, text).unwrap();
    let (status, log) = run(qsd_train(2, &[wcfg.as_os_str()]), LIMIT);
    assert!(status.is_some_and(|s| s.success()), "uninterrupted:\n{log}");
    reference::compare_runs(
        &run_dir(whole.path()),
        &rd,
        "killed on 2 ranks, resumed on 4",
    );
    reference::compare_runs(
        &run_dir(whole.path()),
        &copy,
        "killed on 2 ranks, resumed on 1",
    );
}

/// A TD3 run of `n` agents on `testbed/torque` (replay buffers) named `run`
/// under `dir/runs`.
fn td3_config(dir: &Path, n: usize) -> PathBuf {
    std::fs::write(
        dir.join("t.bd"),
        "env testbed/torque\nbd torque = mean(action) in [-1, 1]\n",
    )
    .unwrap();
    let path = dir.join("td3.yaml");
    std::fs::write(
        &path,
        format!(
            "env: {{ id: testbed/torque, num_envs: 1, max_episode_steps: 50 }}
bd: t.bd
diversity: {{ measure: mean_pairwise }}
backbone: td3
method: qsd-pbt
population: {n}
total_steps: 1000
seed: 5
threads: 1
name: run
out_dir: {out}
td3: {{ hidden: [8, 8], batch_size: 16, buffer_size: 1000, learning_starts: 100, round_steps: 50 }}
lambda: {{ lambda0: 0.5, t0: 1000 }}
pbt: {{ interval: 200 }}
archive: {{ every: 200, eval_episodes: 1 }}
",
            out = dir.join("runs").display()
        ),
    )
    .unwrap();
    path
}

/// The archive method `method` on `td3_config`'s run with 6 agents: no λ,
/// `settings` in place of PBT's, `total` steps per agent, each round (50
/// steps) an archive point and a generation. Returns the config's path
/// (`METHOD.yaml`).
fn archive_config(dir: &Path, method: &str, settings: &str, total: usize) -> PathBuf {
    let src = std::fs::read_to_string(td3_config(dir, 6))
        .unwrap()
        .replace("method: qsd-pbt", &format!("method: {method}"))
        .replace("lambda: { lambda0: 0.5, t0: 1000 }\n", "")
        .replace("pbt: { interval: 200 }\n", settings)
        .replace("total_steps: 1000", &format!("total_steps: {total}"))
        .replace("every: 200", "every: 50");
    assert!(src.contains(settings) && !src.contains("lambda:"), "{src}");
    let cfg = dir.join(format!("{method}.yaml"));
    std::fs::write(&cfg, src).unwrap();
    cfg
}

/// Starts `qsd train` on 2 ranks and kill -9s rank 1 once the first resume
/// point is written; returns the job's exit once it has ended.
fn kill_at_first_resume_point(cfg: &Path, rd: &Path) -> ExitStatus {
    let log = tempfile::NamedTempFile::new().unwrap();
    let mut job = qsd_train(2, &[cfg.as_os_str()])
        .stdout(log.reopen().unwrap())
        .stderr(log.reopen().unwrap())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !rd.join("state").join("state.json").exists() {
        let out = || std::fs::read_to_string(log.path()).unwrap_or_default();
        assert!(t0.elapsed() < LIMIT, "no resume point written:\n{}", out());
        assert!(job.try_wait().unwrap().is_none(), "ended early:\n{}", out());
        std::thread::sleep(Duration::from_millis(20));
    }
    let ranks = ranks_of(job.id());
    assert_eq!(ranks.len(), 2, "the job's ranks: {ranks:?}");
    Command::new("kill")
        .args(["-9", &ranks[1].to_string()])
        .status()
        .unwrap();
    let t1 = Instant::now();
    loop {
        if let Some(s) = job.try_wait().unwrap() {
            return s;
        }
        if t1.elapsed() > Duration::from_secs(60) {
            let _ = job.kill();
            panic!("the other rank hung after a kill -9");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// TD3 agents on every rank keep their replay buffers across `--resume`:
/// rank 0 writes all of them (the other ranks send theirs at archive
/// points), and sends them back on resume, so resuming the same state on 2
/// ranks, on 4 and on one process gives the same archive and checkpoints.
/// (Before, agents off rank 0 had no buffer file and resume stopped.)
#[test]
fn td3_replay_buffers_of_every_rank_persist_and_resume_on_any_layout() {
    let d = tempfile::tempdir().unwrap();
    let cfg = td3_config(d.path(), 4);
    let rd = run_dir(d.path());
    let status = kill_at_first_resume_point(&cfg, &rd);
    assert!(!status.success());
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rd.join("state").join("state.json")).unwrap())
            .unwrap();
    let it = state["iteration"].as_u64().unwrap();
    let files: Vec<&str> = state["experience"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    let want: Vec<String> = (0..4)
        .map(|j| format!("exp-{it}-a{j}.replay.safetensors"))
        .collect();
    assert_eq!(files, want, "one buffer per agent, in agent order");
    for f in &files {
        // A replay buffer with rows in it (the agents stepped ≥ 200 times).
        let buf = std::fs::read(rd.join("state").join(f)).unwrap();
        let t = safetensors::SafeTensors::deserialize(&buf).unwrap();
        assert!(t.tensor("meta").is_ok(), "{f}");
        assert!(buf.len() > 200 * 4, "{f}: {} bytes", buf.len());
    }
    let copies: Vec<PathBuf> = ["k4", "k1"].iter().map(|c| d.path().join(c)).collect();
    for c in &copies {
        assert!(Command::new("cp")
            .arg("-r")
            .arg(&rd)
            .arg(c)
            .status()
            .unwrap()
            .success());
    }
    for (k, dir) in [(2, &rd), (4, &copies[0]), (0, &copies[1])] {
        let args = [cfg.as_os_str(), "--resume".as_ref(), dir.as_os_str()];
        let (status, log) = run(qsd_train(k, &args), LIMIT);
        assert!(
            status.is_some_and(|s| s.success()),
            "resume on {k} ranks:\n{log}"
        );
    }
    let on2 = archive_and_checkpoints(&rd);
    assert_eq!(on2.1.len(), 4 * 5, "5 archive points × 4 agents");
    for (c, k) in copies.iter().zip([4, 1]) {
        assert!(
            archive_and_checkpoints(c) == on2,
            "resumed on {k} ranks differs from resumed on 2"
        );
    }
}

/// `tests/data/ref_mpi.yaml` on 2 ranks against its reference (made on 2
/// ranks before the population methods became types, issue 20): the
/// archive byte for byte, the metrics without their timing fields.
#[test]
fn a_run_on_2_ranks_matches_its_reference() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("ref_mpi.yaml");
    let src = std::fs::read_to_string("tests/data/ref_mpi.yaml").unwrap();
    let spec = std::fs::canonicalize("bd_specs/tunnel_style.bd").unwrap();
    let src = src.replace(
        "../../bd_specs/tunnel_style.bd",
        &spec.display().to_string(),
    );
    std::fs::write(
        &cfg,
        format!(
            "{src}\nout_dir: {}\nname: mpi\n",
            d.path().join("runs").display()
        ),
    )
    .unwrap();
    let (status, log) = run(qsd_train(2, &[cfg.as_os_str()]), LIMIT);
    assert!(status.is_some_and(|s| s.success()), "{log}");
    reference::compare_run(&d.path().join("runs").join("mpi"), "ref_mpi.yaml", "mpi");
}
