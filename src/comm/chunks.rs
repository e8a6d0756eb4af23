//! How a message of any size is cut for MPI, whose counts and displacements
//! are `i32`: at most 2³¹ − 1 elements per call. A paper-scale TD3 run's
//! archive point gathers every rank's replay buffers to rank 0 (~120 MB per
//! 10⁶-step Hopper agent, ~7 GB for 56 agents), past that in one call. Pure
//! arithmetic, so that it is tested without MPI (`mpi_world` calls it).

use std::ops::Range;

/// The most elements one MPI call carries: 1 GiB of bytes, under `i32::MAX`.
pub const MAX_COUNT: usize = 1 << 30;

/// `0..len` cut into consecutive ranges of at most `limit` (none for 0).
pub fn ranges(len: usize, limit: usize) -> impl Iterator<Item = Range<usize>> {
    let limit = limit.max(1);
    (0..len.div_ceil(limit)).map(move |k| k * limit..((k + 1) * limit).min(len))
}

/// A gather of one message per rank to the root in rounds of one
/// collective each: in round `k` every rank gives the `k`-th part of its
/// message (possibly empty), at most `limit / ranks` elements, so one
/// round's counts, displacements and total all stay within `limit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GatherPlan {
    /// Elements per rank and round.
    pub part: usize,
    pub rounds: usize,
}

impl GatherPlan {
    /// The plan for messages of `lens` (one per rank, the same on every
    /// rank: gathered first); `limit` is at least the number of ranks.
    pub fn new(lens: &[usize], limit: usize) -> GatherPlan {
        let part = (limit / lens.len().max(1)).max(1);
        let longest = lens.iter().copied().max().unwrap_or(0);
        GatherPlan {
            part,
            rounds: longest.div_ceil(part),
        }
    }

    /// The range of a message of `len` elements that goes in round `k`.
    pub fn range(&self, len: usize, k: usize) -> Range<usize> {
        (k * self.part).min(len)..((k + 1) * self.part).min(len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_cover_the_message_in_order_within_the_limit() {
        assert_eq!(ranges(0, 4).count(), 0);
        assert_eq!(ranges(4, 4).collect::<Vec<_>>(), vec![0..4]);
        assert_eq!(ranges(9, 4).collect::<Vec<_>>(), vec![0..4, 4..8, 8..9]);
        // A paper-scale message: 7 GB in 1 GiB calls, each an i32 count.
        let big = 7_000_000_000usize;
        let parts: Vec<_> = ranges(big, MAX_COUNT).collect();
        assert_eq!(parts.len(), 7);
        assert_eq!(parts.last().map(|r| r.end), Some(big));
        assert!(parts.iter().all(|r| i32::try_from(r.len()).is_ok()));
        assert!(parts.windows(2).all(|w| w[0].end == w[1].start));
    }

    /// Runs the plan as the root would receive it, for ranks holding
    /// messages of `lens`, and checks what each round hands MPI.
    fn gather(lens: &[usize], limit: usize) -> Vec<Vec<u8>> {
        let messages: Vec<Vec<u8>> = lens
            .iter()
            .enumerate()
            .map(|(r, &n)| (0..n).map(|i| (i * 7 + r) as u8).collect())
            .collect();
        let plan = GatherPlan::new(lens, limit);
        let mut out: Vec<Vec<u8>> = vec![Vec::new(); lens.len()];
        for k in 0..plan.rounds {
            // One gatherv: counts and displacements in the round's buffer.
            let counts: Vec<usize> = lens.iter().map(|&n| plan.range(n, k).len()).collect();
            let total: usize = counts.iter().sum();
            assert!(total <= limit, "round {k}: {total} past {limit}");
            let mut round = Vec::with_capacity(total);
            for (m, &n) in messages.iter().zip(lens) {
                round.extend_from_slice(&m[plan.range(n, k)]);
            }
            let mut at = 0;
            for (r, &c) in counts.iter().enumerate() {
                out[r].extend_from_slice(&round[at..at + c]);
                at += c;
            }
        }
        assert_eq!(out, messages);
        out
    }

    #[test]
    fn a_gather_in_rounds_reassembles_every_message() {
        gather(&[0, 0], 8);
        gather(&[5, 0, 17, 3], 8);
        gather(&[1, 2, 1, 3, 1, 1, 1, 1, 1, 1], 10);
        let plan = GatherPlan::new(&[10, 3], 4);
        assert_eq!((plan.part, plan.rounds), (2, 5));
        assert_eq!(plan.range(3, 1), 2..3);
        assert_eq!(plan.range(3, 4), 3..3);
    }

    #[test]
    fn a_paper_scale_gather_fits_in_i32_counts() {
        // 56 ranks, one 10^6-step Hopper agent's buffers each (~120 MB).
        let lens = vec![120_000_000usize; 56];
        let plan = GatherPlan::new(&lens, MAX_COUNT);
        let round_total = plan.part * lens.len();
        assert!(i32::try_from(round_total).is_ok());
        assert_eq!(plan.rounds, 120_000_000usize.div_ceil(plan.part));
        assert!(plan.rounds <= 7, "{plan:?}");
    }
}
