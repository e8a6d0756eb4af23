//! The MPI side of [`super::Comm`] (feature `mpi`): rsmpi over the system's
//! MPI (OpenMPI on Debian). Only the main thread calls MPI (`Funneled`): the
//! agents' rayon threads never do.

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

    /// MPI_Bcast of a length, then of the bytes.
    pub(super) fn broadcast(&self, root: usize, bytes: Vec<u8>) -> Result<Vec<u8>, CommError> {
        let world = self.universe.world();
        let root_p = world.process_at_rank(root as i32);
        let mut len = bytes.len() as u64;
        root_p.broadcast_into(&mut len);
        count(len as usize)?;
        let mut buf = if self.rank == root {
            bytes
        } else {
            vec![0u8; len as usize]
        };
        root_p.broadcast_into(&mut buf[..]);
        Ok(buf)
    }

    pub(super) fn send(&self, to: usize, bytes: &[u8]) -> Result<(), CommError> {
        count(bytes.len())?;
        self.universe
            .world()
            .process_at_rank(to as i32)
            .send_with_tag(bytes, TAG);
        Ok(())
    }

    pub(super) fn receive(&self, from: usize) -> Result<Vec<u8>, CommError> {
        let (bytes, _) = self
            .universe
            .world()
            .process_at_rank(from as i32)
            .receive_vec_with_tag::<u8>(TAG);
        Ok(bytes)
    }

    /// MPI_Gather of the lengths, then MPI_Gatherv of the bytes, to rank 0.
    pub(super) fn gather_to_root(&self, bytes: Vec<u8>) -> Result<Option<Vec<Vec<u8>>>, CommError> {
        let world = self.universe.world();
        let root = world.process_at_rank(0);
        let len = bytes.len() as u64;
        if self.rank != 0 {
            root.gather_into(&len);
            count(bytes.len())?;
            root.gather_varcount_into(&bytes[..]);
            return Ok(None);
        }
        let mut lens = vec![0u64; self.size];
        root.gather_into_root(&len, &mut lens[..]);
        let sizes: Vec<usize> = lens.iter().map(|&n| n as usize).collect();
        let c = sizes
            .iter()
            .map(|&n| count(n))
            .collect::<Result<Vec<_>, _>>()?;
        let mut displs = Vec::with_capacity(sizes.len());
        let mut at = 0usize;
        for &n in &sizes {
            displs.push(count(at)?);
            at += n;
        }
        let mut buf = vec![0u8; at];
        {
            let mut part = PartitionMut::new(&mut buf[..], c, displs);
            root.gather_varcount_into_root(&bytes[..], &mut part);
        }
        let mut out = Vec::with_capacity(self.size);
        let mut at = 0;
        for n in sizes {
            out.push(buf[at..at + n].to_vec());
            at += n;
        }
        Ok(Some(out))
    }

    pub(super) fn barrier(&self) {
        self.universe.world().barrier();
    }

    pub(super) fn abort(&self, code: i32) -> ! {
        self.universe.world().abort(code)
    }
}
