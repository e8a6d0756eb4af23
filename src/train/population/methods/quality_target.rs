//! QSD-PBT's diversity target at an agent's quality level (`lambda.target:
//! archive`, beyond the paper; issue 22).
//!
//! The QSD score (eq. 1) measures, per quality interval, the diversity of
//! the checkpoints archived there by different agents, across time. The
//! paper's push measures agent j against the current population only, whose
//! other members may sit at other quality levels. This target adds the
//! archived BDs of the *other* agents whose quality is within a window
//! around R_j, so ∂Div/∂B̂_j points away from what j's next checkpoints will
//! be scored against. An agent's own archived BDs are left out: the score
//! never puts two checkpoints of one agent in one sample when each agent
//! contributes one (C.3's alternating sampler).

use crate::diversity::{Matrix, Measure};

/// The archive as the target reads it: every archived (agent, quality, BD).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ArchivedBds {
    pub records: Vec<(usize, f64, Vec<f64>)>,
}

impl ArchivedBds {
    /// Appends one archive point's evaluations (agent order).
    pub fn push_point(&mut self, evals: &[(f64, Vec<f64>)]) {
        for (j, (q, bd)) in evals.iter().enumerate() {
            self.records.push((j, *q, bd.clone()));
        }
    }

    /// The quality range the window is a fraction of: the archive's and the
    /// running returns', with 0 in it (returns may be all negative).
    fn range(&self, returns: &[f64]) -> (f64, f64) {
        let qs = self
            .records
            .iter()
            .map(|r| r.1)
            .chain(returns.iter().copied());
        qs.fold((0.0f64, 0.0f64), |(lo, hi), q| (lo.min(q), hi.max(q)))
    }

    /// Per agent, ∂Div/∂B̂_j over {B̂_j, the others' B̂, the others'
    /// archived BDs within ± `window` of the range around R_j}; `None` for
    /// an agent whose set has fewer than two rows.
    pub fn gradients(
        &self,
        measure: &Measure,
        bds: &[Vec<f64>],
        returns: &[f64],
        window: f64,
    ) -> Result<Vec<Option<Vec<f64>>>, String> {
        let (lo, hi) = self.range(returns);
        let half = window * (hi - lo);
        (0..bds.len())
            .map(|j| {
                let mut rows: Vec<&[f64]> = vec![&bds[j]];
                rows.extend(
                    (0..bds.len())
                        .filter(|&k| k != j)
                        .map(|k| bds[k].as_slice()),
                );
                rows.extend(
                    self.records
                        .iter()
                        .filter(|(a, q, _)| *a != j && (q - returns[j]).abs() <= half)
                        .map(|(_, _, b)| b.as_slice()),
                );
                if rows.len() < 2 {
                    return Ok(None);
                }
                let b = Matrix::from_rows(&rows).map_err(|e| e.to_string())?;
                let (_, g) = measure.try_value_and_grad(&b).map_err(|e| e.to_string())?;
                Ok(Some(g.row(0).to_vec()))
            })
            .collect()
    }

    /// The records as one tensor row each, `[agent, quality, bd…]`, for the
    /// resume point.
    pub fn to_rows(&self) -> Vec<Vec<f64>> {
        self.records
            .iter()
            .map(|(a, q, b)| {
                [*a as f64, *q]
                    .into_iter()
                    .chain(b.iter().copied())
                    .collect()
            })
            .collect()
    }

    pub fn from_rows(rows: Vec<Vec<f64>>) -> Result<ArchivedBds, String> {
        let records = rows
            .into_iter()
            .map(|r| match r.as_slice() {
                [a, q, bd @ ..] if *a >= 0.0 && a.fract() == 0.0 => {
                    Ok((*a as usize, *q, bd.to_vec()))
                }
                _ => Err(format!(
                    "an archived-BD row {r:?} is not [agent, quality, bd…]"
                )),
            })
            .collect::<Result<_, _>>()?;
        Ok(ArchivedBds { records })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diversity::{MeasureKind, Norm};

    fn l2() -> Measure {
        Measure::new(MeasureKind::MeanPairwise { norm: Norm::L2 }, vec![1.0])
    }

    #[test]
    fn without_an_archive_the_gradient_is_the_populations() {
        let bds = vec![vec![0.0], vec![1.0]];
        let g = ArchivedBds::default()
            .gradients(&l2(), &bds, &[1.0, 1.0], 0.1)
            .unwrap();
        let full = l2().grad(&Matrix::from_rows(&bds).unwrap());
        assert_eq!(g[0].as_deref(), Some(full.row(0)));
        assert_eq!(g[1].as_deref(), Some(full.row(1)));
    }

    #[test]
    fn the_push_points_away_from_other_agents_archived_bds_at_its_quality() {
        // Agent 0 at quality 10, BD 0.5; the population's other agent sits
        // at 0.5 too (no direction). Agent 1's archive at quality 10 lies at
        // 0.9, so agent 0 is pushed down, away from it; a record at quality
        // 50 (outside the window) and agent 0's own record are ignored.
        let a = ArchivedBds {
            records: vec![
                (1, 10.0, vec![0.9]),
                (1, 50.0, vec![0.0]),
                (0, 10.0, vec![0.0]),
            ],
        };
        let bds = vec![vec![0.5], vec![0.5]];
        let g = a.gradients(&l2(), &bds, &[10.0, 40.0], 0.1).unwrap();
        let g0 = g[0].as_ref().unwrap()[0];
        assert!(g0 < 0.0, "{g0}");
        // Agent 1 (R 40; range [0, 50], so ± 5): agent 0's record at
        // quality 10 is outside, its own are excluded: the population's.
        let full = l2().grad(&Matrix::from_rows(&bds).unwrap());
        assert_eq!(g[1].as_deref(), Some(full.row(1)));
    }

    #[test]
    fn rows_round_trip_and_bad_rows_are_refused() {
        let a = ArchivedBds {
            records: vec![(2, -3.5, vec![0.25, 1.0])],
        };
        assert_eq!(ArchivedBds::from_rows(a.to_rows()).unwrap(), a);
        assert!(ArchivedBds::from_rows(vec![vec![1.5, 0.0]]).is_err());
        assert!(ArchivedBds::from_rows(vec![vec![1.0]]).is_err());
    }
}
