//! Which rank owns which agents: contiguous blocks in agent order, the first
//! `N mod K` ranks one agent more, so that gathering the blocks in rank order
//! gives the agents in agent order.

use std::ops::Range;

/// N agents over K ranks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    n: usize,
    k: usize,
}

impl Split {
    /// A split of `n` agents over `k` ranks; every rank must own at least one
    /// agent (K > N is an error, reported before training starts).
    pub fn new(n: usize, k: usize) -> Result<Split, super::CommError> {
        if k == 0 {
            return Err(super::CommError::Split("no ranks".into()));
        }
        if k > n {
            return Err(super::CommError::Split(format!(
                "{k} ranks for a population of {n}: every rank needs an agent; start at most \
                 {n} ranks (mpirun -n {n}) or raise `population:`"
            )));
        }
        Ok(Split { n, k })
    }

    /// The population size N.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The number of ranks K.
    pub fn ranks(&self) -> usize {
        self.k
    }

    /// The agents rank `r` owns.
    pub fn agents(&self, r: usize) -> Range<usize> {
        let (q, extra) = (self.n / self.k, self.n % self.k);
        let start = r * q + r.min(extra);
        start..start + q + usize::from(r < extra)
    }

    /// The rank that owns agent `j`.
    pub fn owner(&self, j: usize) -> usize {
        (0..self.k)
            .find(|&r| self.agents(r).contains(&j))
            .unwrap_or(self.k - 1)
    }

    /// Every rank's block, in rank order.
    pub fn blocks(&self) -> impl Iterator<Item = Range<usize>> + '_ {
        (0..self.k).map(|r| self.agents(r))
    }

    /// Agents per rank.
    pub fn counts(&self) -> Vec<usize> {
        self.blocks().map(|b| b.len()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_contiguous_balanced_and_cover_every_agent_once() {
        for n in 1..12 {
            for k in 1..=n {
                let s = Split::new(n, k).unwrap();
                let all: Vec<usize> = s.blocks().flatten().collect();
                assert_eq!(all, (0..n).collect::<Vec<_>>(), "n {n} k {k}");
                let c = s.counts();
                assert!(c.iter().max().unwrap() - c.iter().min().unwrap() <= 1);
                for j in 0..n {
                    assert!(s.agents(s.owner(j)).contains(&j));
                }
            }
        }
        let s = Split::new(10, 4).unwrap();
        assert_eq!(s.counts(), vec![3, 3, 2, 2]);
        assert_eq!(s.agents(2), 6..8);
        assert_eq!(s.owner(9), 3);
    }

    #[test]
    fn more_ranks_than_agents_is_an_error() {
        let e = Split::new(2, 4).unwrap_err().to_string();
        assert!(e.contains("4 ranks for a population of 2"), "{e}");
        assert!(e.contains("mpirun -n 2"), "{e}");
        assert!(Split::new(3, 0).is_err());
    }
}
