//! The communication layer: a population split across processes (MPI ranks)
//! and the few exchanges that cross agents. One type, [`Comm`], with a
//! single-process implementation (every exchange is the identity) and, with
//! the cargo feature `mpi`, one on MPI (rsmpi over the system's OpenMPI).
//!
//! Every exchange is a collective that all ranks enter in the same order with
//! rows in agent order, so a population's numbers do not depend on how its
//! agents are split ([`Split`]): the determinism across layouts rests on that.
//! An error on one rank must end the job ([`Comm::abort`]), never leave the
//! others waiting in a collective.
//!
//! ```
//! let comm = qsd::comm::Comm::single();
//! let split = qsd::comm::Split::new(3, comm.size()).unwrap();
//! let rows = comm.all_gather_rows(&split, &[vec![1.0], vec![2.0], vec![3.0]]).unwrap();
//! assert_eq!(rows, vec![vec![1.0], vec![2.0], vec![3.0]]);
//! ```

pub mod chunks;
mod launch;
#[cfg(feature = "mpi")]
mod mpi_world;
mod split;
pub mod tensors;

pub use launch::{launched_size, Launch};
pub use split::Split;

use std::cell::Cell;
use std::time::Duration;
#[cfg(feature = "mpi")]
use std::time::Instant;

/// What can go wrong in the communication layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommError {
    /// Launched by `mpirun`/`srun` with several ranks, but built without MPI.
    #[error(
        "this qsd was started as one of {size} MPI ranks, but it was built without the `mpi` \
         feature; build it with `cargo build --release --features mpi` (OpenMPI and libclang: \
         scripts/setup.sh), or run it without mpirun"
    )]
    NoMpi { size: usize },
    /// The population cannot be split across the ranks.
    #[error("{0}")]
    Split(String),
    /// A rank was started with other inputs than rank 0.
    #[error(
        "rank {rank} was started with a different {what} than rank 0; every rank must read the \
         same files (a shared filesystem, or the same copy on every host)"
    )]
    Mismatch { rank: usize, what: String },
    /// MPI itself failed (initialization, a message too large for one MPI count).
    #[error("MPI: {0}")]
    Mpi(String),
}

/// The processes of one run.
pub struct Comm {
    inner: Inner,
    /// Bytes this rank sent plus received in exchanges (for the scaling
    /// measurement: docs/scale.md).
    bytes: Cell<u64>,
    /// Time this rank spent inside exchanges, waiting included.
    waited: Cell<Duration>,
}

enum Inner {
    Single,
    #[cfg(feature = "mpi")]
    Mpi(mpi_world::MpiWorld),
}

impl Comm {
    /// One process: every exchange is the identity.
    pub fn single() -> Comm {
        Comm {
            inner: Inner::Single,
            bytes: Cell::new(0),
            waited: Cell::new(Duration::ZERO),
        }
    }

    /// The processes this one was started among: MPI when a launcher
    /// (`mpirun`, `srun`) started several ranks and the feature `mpi` is on;
    /// one process otherwise. Several ranks without the feature is an error
    /// that says how to build with it.
    pub fn from_env() -> Result<Comm, CommError> {
        Self::from_launch(Launch::from_env())
    }

    fn from_launch(launch: Launch) -> Result<Comm, CommError> {
        match launch {
            Launch::Alone | Launch::Ranks(1) => Ok(Comm::single()),
            #[cfg(feature = "mpi")]
            Launch::Ranks(_) => Ok(Comm {
                inner: Inner::Mpi(mpi_world::MpiWorld::init()?),
                bytes: Cell::new(0),
                waited: Cell::new(Duration::ZERO),
            }),
            #[cfg(not(feature = "mpi"))]
            Launch::Ranks(size) => Err(CommError::NoMpi { size }),
        }
    }

    /// This process's rank, 0-based.
    pub fn rank(&self) -> usize {
        match &self.inner {
            Inner::Single => 0,
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => w.rank(),
        }
    }

    /// The number of ranks.
    pub fn size(&self) -> usize {
        match &self.inner {
            Inner::Single => 1,
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => w.size(),
        }
    }

    /// Rank 0 writes the run directory.
    pub fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// Bytes sent plus received by this rank so far.
    pub fn bytes_exchanged(&self) -> u64 {
        self.bytes.get()
    }

    /// Time spent in exchanges by this rank so far.
    pub fn time_in_exchanges(&self) -> Duration {
        self.waited.get()
    }

    /// Runs one exchange, counting its bytes and time.
    #[cfg(feature = "mpi")]
    fn timed<T>(&self, f: impl FnOnce() -> Result<(T, u64), CommError>) -> Result<T, CommError> {
        let t0 = Instant::now();
        let out = f();
        self.waited.set(self.waited.get() + t0.elapsed());
        let (value, bytes) = out?;
        self.bytes.set(self.bytes.get() + bytes);
        Ok(value)
    }

    /// All-gather of per-agent rows: each rank passes the rows of its own
    /// agents (`split.agents(rank)`, in order), every rank gets all N rows in
    /// agent order. Rows may differ in length (bit-exact f64s).
    pub fn all_gather_rows(
        &self,
        split: &Split,
        local: &[Vec<f64>],
    ) -> Result<Vec<Vec<f64>>, CommError> {
        let mine = split.agents(self.rank());
        if local.len() != mine.len() {
            return Err(CommError::Mpi(format!(
                "rank {} passed {} rows for its {} agents",
                self.rank(),
                local.len(),
                mine.len()
            )));
        }
        match &self.inner {
            Inner::Single => Ok(local.to_vec()),
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => self.timed(|| {
                // Lengths first (one u64 per agent), then the flat values.
                let lens: Vec<u64> = local.iter().map(|r| r.len() as u64).collect();
                let all_lens = w.all_gather_varcount(&lens, &split.counts())?;
                let flat: Vec<f64> = local.iter().flatten().copied().collect();
                let counts = split
                    .blocks()
                    .map(|r| all_lens[r].iter().sum::<u64>() as usize)
                    .collect::<Vec<_>>();
                let values = w.all_gather_varcount(&flat, &counts)?;
                let mut rows = Vec::with_capacity(split.n());
                let mut at = 0;
                for &len in &all_lens {
                    rows.push(values[at..at + len as usize].to_vec());
                    at += len as usize;
                }
                let bytes = 8 * (all_lens.len() + values.len()) as u64;
                Ok((rows, bytes))
            }),
        }
    }

    /// `root`'s bytes on every rank (`bytes` is read on `root` only).
    pub fn broadcast_bytes(&self, root: usize, bytes: Vec<u8>) -> Result<Vec<u8>, CommError> {
        self.check_rank(root)?;
        match &self.inner {
            Inner::Single => Ok(bytes),
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => self.timed(|| {
                let out = w.broadcast(root, bytes)?;
                let n = out.len() as u64;
                Ok((out, n))
            }),
        }
    }

    /// Point to point, from rank `from` to rank `to`: the sender passes
    /// `Some(bytes)`, the receiver gets `Some`; any other rank does nothing
    /// and gets `None`. On one rank (`from == to`) the bytes pass through.
    pub fn transfer_bytes(
        &self,
        from: usize,
        to: usize,
        bytes: Option<Vec<u8>>,
    ) -> Result<Option<Vec<u8>>, CommError> {
        self.check_rank(from)?;
        self.check_rank(to)?;
        let me = self.rank();
        if from == to || (me != from && me != to) {
            return Ok(if me == to { bytes } else { None });
        }
        match &self.inner {
            Inner::Single => Ok(bytes),
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => self.timed(|| {
                if me == from {
                    let b = bytes.ok_or_else(|| {
                        CommError::Mpi(format!("rank {me} sends to rank {to} but has no bytes"))
                    })?;
                    w.send(to, &b)?;
                    Ok((None, b.len() as u64))
                } else {
                    let b = w.receive(from)?;
                    let n = b.len() as u64;
                    Ok((Some(b), n))
                }
            }),
        }
    }

    /// Every rank's bytes on rank 0, in rank order (`None` elsewhere).
    pub fn gather_bytes(&self, bytes: Vec<u8>) -> Result<Option<Vec<Vec<u8>>>, CommError> {
        match &self.inner {
            Inner::Single => Ok(Some(vec![bytes])),
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => self.timed(|| {
                let sent = bytes.len() as u64;
                let out = w.gather_to_root(bytes)?;
                let got = out
                    .as_ref()
                    .map_or(0, |v| v.iter().map(|b| b.len() as u64).sum());
                Ok((out, sent + got))
            }),
        }
    }

    fn check_rank(&self, r: usize) -> Result<(), CommError> {
        if r < self.size() {
            Ok(())
        } else {
            Err(CommError::Mpi(format!(
                "rank {r} does not exist ({} ranks)",
                self.size()
            )))
        }
    }

    /// Waits until every rank is here.
    pub fn barrier(&self) {
        match &self.inner {
            Inner::Single => {}
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => {
                let t0 = Instant::now();
                w.barrier();
                self.waited.set(self.waited.get() + t0.elapsed());
            }
        }
    }

    /// The start-up check: every rank hashes what it read (config, spec) and
    /// the hashes are compared with rank 0's. Every rank gets the same answer,
    /// an error naming the first rank that differs.
    pub fn check_same(&self, what: &str, bytes: &[u8]) -> Result<(), CommError> {
        let hash = fingerprint(bytes);
        let hashes = match &self.inner {
            Inner::Single => vec![hash],
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => {
                let ones = vec![1; w.size()];
                self.timed(|| Ok((w.all_gather_varcount(&[hash], &ones)?, 8)))?
            }
        };
        match first_mismatch(&hashes) {
            Some(rank) => Err(CommError::Mismatch {
                rank,
                what: what.to_string(),
            }),
            None => Ok(()),
        }
    }

    /// Ends the whole job from this rank (an error here must not leave the
    /// other ranks waiting in a collective). On one process it just exits.
    pub fn abort(&self, code: i32) -> ! {
        match &self.inner {
            Inner::Single => std::process::exit(code),
            #[cfg(feature = "mpi")]
            Inner::Mpi(w) => w.abort(code),
        }
    }
}

/// A stable 64-bit fingerprint of bytes (FNV-1a: the same on every host and
/// build, unlike std's `DefaultHasher`, whose algorithm may change).
pub fn fingerprint(bytes: &[u8]) -> u64 {
    use std::hash::Hasher;
    let mut h = fnv::FnvHasher::default();
    h.write(bytes);
    h.finish()
}

/// The first rank whose hash differs from rank 0's.
fn first_mismatch(hashes: &[u64]) -> Option<usize> {
    let first = *hashes.first()?;
    hashes.iter().position(|&h| h != first)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_process_exchanges_are_the_identity() {
        let c = Comm::single();
        assert_eq!((c.rank(), c.size(), c.is_root()), (0, 1, true));
        let split = Split::new(2, 1).unwrap();
        let rows = vec![vec![1.5, f64::MIN_POSITIVE], vec![]];
        assert_eq!(c.all_gather_rows(&split, &rows).unwrap(), rows);
        assert_eq!(c.broadcast_bytes(0, vec![7, 8]).unwrap(), vec![7, 8]);
        assert_eq!(
            c.transfer_bytes(0, 0, Some(vec![1])).unwrap(),
            Some(vec![1])
        );
        assert_eq!(c.gather_bytes(vec![3]).unwrap(), Some(vec![vec![3]]));
        c.barrier();
        assert!(c.broadcast_bytes(1, vec![]).is_err());
        c.check_same("config", b"a: 1").unwrap();
        assert_eq!(c.bytes_exchanged(), 0);
    }

    #[test]
    fn rows_for_other_agents_than_ones_own_are_an_error() {
        let c = Comm::single();
        let split = Split::new(3, 1).unwrap();
        let e = c.all_gather_rows(&split, &[vec![1.0]]).unwrap_err();
        assert!(e.to_string().contains("1 rows for its 3 agents"), "{e}");
    }

    #[test]
    fn the_mismatch_names_the_first_differing_rank() {
        assert_eq!(first_mismatch(&[5, 5, 5]), None);
        assert_eq!(first_mismatch(&[5, 5, 6, 7]), Some(2));
        assert_ne!(fingerprint(b"seed: 1"), fingerprint(b"seed: 2"));
        // FNV-1a's published test vector: the fingerprint is stable.
        assert_eq!(fingerprint(b"a"), 0xaf63dc4c8601ec8c);
        let e = CommError::Mismatch {
            rank: 3,
            what: "config".into(),
        };
        assert!(e
            .to_string()
            .starts_with("rank 3 was started with a different config"));
    }

    #[test]
    fn several_ranks_without_the_feature_say_how_to_build_it() {
        // With the feature, MPI_Init outside mpirun is not tried in a unit
        // test: tests/mpi.rs covers that side under mpirun.
        #[cfg(not(feature = "mpi"))]
        {
            let e = Comm::from_launch(Launch::Ranks(4))
                .err()
                .unwrap()
                .to_string();
            assert!(e.contains("one of 4 MPI ranks"), "{e}");
            assert!(e.contains("--features mpi"), "{e}");
        }
        assert_eq!(Comm::from_launch(Launch::Ranks(1)).unwrap().size(), 1);
        assert_eq!(Comm::from_launch(Launch::Alone).unwrap().size(), 1);
    }
}
