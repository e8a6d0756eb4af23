//! The MPI side of [`super::Comm`] (feature `mpi`): rsmpi over the system's
//! MPI (OpenMPI on Debian). Only the main thread calls MPI (`Funneled`): the
//! agents' rayon threads never do.
//!
//! The byte messages (broadcast, point-to-point, gather) go in calls of at
//! most [`MAX_COUNT`] bytes each (`chunks`): MPI counts are `i32`, and an
//! archive point of a paper-scale TD3 run gathers gigabytes to rank 0.

use super::chunks::{ranges, GatherPlan, MAX_COUNT};
use super::CommError;
use mpi::datatype::PartitionMut;
use mpi::environment::Universe;
use mpi::traits::*;
use mpi::Count;

/// The tag of the point-to-point messages (PBT copies); collectives need none.
const TAG: i32 = 13;

pub(super) struct MpiWorld {
    /// Finalizes MPI when dropped, after the run.
    universe: Universe,
    rank: usize,
    size: usize,
}

/// An MPI count (i32) for a length, or an error past 2^31 - 1 elements.
fn count(n: usize) -> Result<Count, CommError> {
    Count::try_from(n).map_err(|_| {
        CommError::Mpi(format!(
            "a message of {n} elements is past MPI's limit of {} per exchange",
            Count::MAX
        ))
    })
}

impl MpiWorld {
    pub(super) fn init() -> Result<MpiWorld, CommError> {
        let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Funneled)
            .ok_or_else(|| CommError::Mpi("MPI was initialized twice".into()))?;
        let world = universe.world();
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        Ok(MpiWorld {
            universe,
            rank,
            size,
        })
    }

    pub(super) fn rank(&self) -> usize {
        self.rank
    }

    pub(super) fn size(&self) -> usize {
        self.size
    }

    /// MPI_Allgatherv: rank r contributes `counts[r]` values.
    pub(super) fn all_gather_varcount<T>(
        &self,
        local: &[T],
        counts: &[usize],
    ) -> Result<Vec<T>, CommError>
    where
        T: Equivalence + Copy + Default,
    {
        if counts.len() != self.size || counts[self.rank] != local.len() {
            return Err(CommError::Mpi(format!(
                "rank {} gives {} values where {:?} per rank were expected",
                self.rank,
                local.len(),
                counts
            )));
        }
        let c = counts
            .iter()
            .map(|&n| count(n))
            .collect::<Result<Vec<_>, _>>()?;
        let mut displs = Vec::with_capacity(c.len());
        let mut at = 0usize;
        for &n in counts {
            displs.push(count(at)?);
            at += n;
        }
        count(at)?;
        let mut buf = vec![T::default(); at];
        {
            let mut part = PartitionMut::new(&mut buf[..], c, displs);
            self.universe
                .world()
                .all_gather_varcount_into(local, &mut part);
        }
        Ok(buf)
    }

    /// MPI_Bcast of a length, then of the bytes in parts.
    pub(super) fn broadcast(&self, root: usize, bytes: Vec<u8>) -> Result<Vec<u8>, CommError> {
        let world = self.universe.world();
        let root_p = world.process_at_rank(root as i32);
        let mut len = bytes.len() as u64;
        root_p.broadcast_into(&mut len);
        let mut buf = if self.rank == root {
            bytes
        } else {
            vec![0u8; len as usize]
        };
        for r in ranges(buf.len(), MAX_COUNT) {
            root_p.broadcast_into(&mut buf[r]);
        }
        Ok(buf)
    }

    /// The length, then the bytes in parts; MPI keeps messages of one tag
    /// between two ranks in order.
    pub(super) fn send(&self, to: usize, bytes: &[u8]) -> Result<(), CommError> {
        let world = self.universe.world();
        let dest = world.process_at_rank(to as i32);
        dest.send_with_tag(&(bytes.len() as u64), TAG);
        for r in ranges(bytes.len(), MAX_COUNT) {
            dest.send_with_tag(&bytes[r], TAG);
        }
        Ok(())
    }

    pub(super) fn receive(&self, from: usize) -> Result<Vec<u8>, CommError> {
        let world = self.universe.world();
        let src = world.process_at_rank(from as i32);
        let (len, _) = src.receive_with_tag::<u64>(TAG);
        let mut buf = vec![0u8; len as usize];
        for r in ranges(buf.len(), MAX_COUNT) {
            let n = r.len();
            let status = src.receive_into_with_tag(&mut buf[r], TAG);
            if status.count(u8::equivalent_datatype()) as usize != n {
                return Err(CommError::Mpi(format!(
                    "rank {from} sent a part of {} bytes where {n} were expected",
                    status.count(u8::equivalent_datatype())
                )));
            }
        }
        Ok(buf)
    }

    /// MPI_Gather of the lengths, then MPI_Gatherv rounds of the bytes to
    /// rank 0 ([`GatherPlan`]: each round within MPI's i32 counts).
    pub(super) fn gather_to_root(&self, bytes: Vec<u8>) -> Result<Option<Vec<Vec<u8>>>, CommError> {
        let world = self.universe.world();
        let root = world.process_at_rank(0);
        let len = bytes.len() as u64;
        let mut lens = vec![0u64; self.size];
        if self.rank == 0 {
            root.gather_into_root(&len, &mut lens[..]);
        } else {
            root.gather_into(&len);
        }
        // Every rank needs the plan, so the lengths are shared first.
        root.broadcast_into(&mut lens[..]);
        let sizes: Vec<usize> = lens.iter().map(|&n| n as usize).collect();
        let plan = GatherPlan::new(&sizes, MAX_COUNT);
        // Only rank 0 receives: the others hold no room for the messages.
        let room = |n: usize| Vec::with_capacity(if self.rank == 0 { n } else { 0 });
        let mut out: Vec<Vec<u8>> = sizes.iter().map(|&n| room(n)).collect();
        for k in 0..plan.rounds {
            let mine = &bytes[plan.range(bytes.len(), k)];
            if self.rank != 0 {
                root.gather_varcount_into(mine);
                continue;
            }
            let parts: Vec<usize> = sizes.iter().map(|&n| plan.range(n, k).len()).collect();
            let mut buf = vec![0u8; parts.iter().sum()];
            let mut displs = Vec::with_capacity(parts.len());
            let mut at = 0usize;
            for &n in &parts {
                displs.push(count(at)?);
                at += n;
            }
            let counts = parts
                .iter()
                .map(|&n| count(n))
                .collect::<Result<Vec<_>, _>>()?;
            {
                let mut part = PartitionMut::new(&mut buf[..], counts, displs);
                root.gather_varcount_into_root(mine, &mut part);
            }
            let mut at = 0;
            for (o, n) in out.iter_mut().zip(parts) {
                o.extend_from_slice(&buf[at..at + n]);
                at += n;
            }
        }
        Ok((self.rank == 0).then_some(out))
    }

    pub(super) fn barrier(&self) {
        self.universe.world().barrier();
    }

    pub(super) fn abort(&self, code: i32) -> ! {
        self.universe.world().abort(code)
    }
}
