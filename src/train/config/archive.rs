//! The `archive:` section: when each agent is evaluated and checkpointed
//! into `archive.jsonl`, the record `qsd score` reads.

use super::{Count, KeyProblem, Loaded};
use crate::yaml;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArchiveConfig {
    /// Evaluate and checkpoint every agent every this many agent env steps.
    pub every: Count,
    /// Instead of `every`: this many archive points spread evenly over
    /// `total_steps`, so that the archive's resolution in time (and the
    /// QSD score's chance to see each quality level an agent passes
    /// through) does not depend on the budget.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub points: Option<Count>,
    pub eval_episodes: Count,
    /// Evaluate the greedy policy (argmax / mean) instead of sampling.
    pub deterministic: bool,
}

impl Default for ArchiveConfig {
    fn default() -> Self {
        ArchiveConfig {
            every: Count(10_000),
            points: None,
            eval_episodes: Count(5),
            deterministic: false,
        }
    }
}

impl ArchiveConfig {
    /// The archive's cadence in agent env steps: `every`, or with
    /// `points`, `total_steps / points` rounded up (an archive point is
    /// taken at the first round end at or past each multiple, and always
    /// at the end).
    pub fn every_steps(&self, total_steps: Count) -> u64 {
        match self.points {
            Some(p) => (total_steps.0 as u64).div_ceil(p.0 as u64),
            None => self.every.0 as u64,
        }
    }
}

/// `every` and `points` both set the cadence; a config names one.
pub(super) fn problems(l: &Loaded) -> Vec<KeyProblem> {
    let both = [["archive", "every"], ["archive", "points"]]
        .iter()
        .all(|k| yaml::locate_key(&l.src, k).is_some());
    match both {
        true => vec![(
            vec!["archive", "points"],
            "`archive.points` and `archive.every` both set the archive's cadence: keep one \
             (`points` spreads that many archive points over `total_steps`)"
                .into(),
        )],
        false => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{err, OK};
    use super::super::*;

    fn cadence(archive: &str, total: usize) -> u64 {
        let src = format!("{OK}archive: {archive}\n");
        let c = parse(&src, "c.yaml", PathBuf::from(".")).unwrap().config;
        c.archive.every_steps(Count(total))
    }

    #[test]
    fn points_divide_the_budget_rounding_up() {
        assert_eq!(cadence("{ every: 300 }", 1000), 300);
        assert_eq!(cadence("{ points: 4 }", 1000), 250);
        assert_eq!(cadence("{ points: 3 }", 1000), 334);
        assert_eq!(cadence("{ points: 5000 }", 1000), 1);
    }

    #[test]
    fn points_and_every_together_or_zero_points_are_located_errors() {
        let e = err(&format!("{OK}archive:\n  every: 500\n  points: 20\n"));
        assert!(
            e.starts_with("c.yaml:7:3:") && e.contains("both set the archive's cadence"),
            "{e}"
        );
        let e = err(&format!("{OK}archive: {{ points: 0 }}\n"));
        assert!(e.starts_with("c.yaml:5:12:") && e.contains(">= 1"), "{e}");
    }
}
