//! The communication layer under a real `mpirun` (feature `mpi`; OpenMPI from
//! scripts/setup.sh). Each outer test starts `mpirun --oversubscribe -n K` on
//! this very test binary, filtered to one `#[ignore]`d inner test that only
//! runs with `QSD_MPI_INNER` set, and judges the job by its exit: an assertion
//! that fails on any rank fails the job.
#![cfg(feature = "mpi")]

use qsd::comm::{tensors, Comm, CommError, Split};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Runs `inner` on `k` ranks; the exit status (None: killed after `limit`)
/// and everything the ranks printed.
fn mpirun(k: usize, inner: &str, limit: Duration) -> (Option<ExitStatus>, String) {
    let exe = std::env::current_exe().unwrap();
    let log = tempfile::NamedTempFile::new().unwrap();
    let mut child = Command::new("mpirun")
        .args(["--oversubscribe", "-n", &k.to_string()])
        .arg(&exe)
        .args([
            inner,
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("QSD_MPI_INNER", "1")
        // CI runs as root: OpenMPI's allow-run-as-root switches.
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .stdin(Stdio::null())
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
