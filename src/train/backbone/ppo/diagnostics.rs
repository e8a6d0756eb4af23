//! What one PPO update says about the diversity push (issue 22, step 2):
//! how well V_B predicts the BDs of the rollout's finished episodes, and
//! how large the diversity advantage is beside the quality advantage.
//!
//! Both are read from numbers the update computes anyway (V_B's outputs
//! before the update, the episodes' exact final BDs, the advantages), so
//! they change nothing the update does.

use crate::train::backbone::Losses;

/// One update's diagnostics, added to its losses line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PushDiagnostics {
    /// Per BD entry: R² of V_B's prediction against the exact final BD, over
    /// the samples whose episode ends inside the rollout (`None` when fewer
    /// than two such samples, or the BD did not vary over them).
    pub bd_r2: Vec<Option<f64>>,
    /// mean |λ·D| / (mean |norm A_R| + mean |λ·D|), A_R standardized over
    /// the rollout: the diversity term's share of the policy's advantage
    /// (`None` without a push).
    pub div_share: Option<f64>,
}

impl PushDiagnostics {
    /// `pred` and `target` are `n × l` (time-major samples, BD entries);
    /// `mc[s]` is whether sample `s`'s target is a finished episode's BD.
    pub fn r2(pred: &[f64], target: &[f32], mc: &[bool], l: usize) -> Vec<Option<f64>> {
        (0..l)
            .map(|i| {
                let pairs: Vec<(f64, f64)> = mc
                    .iter()
                    .enumerate()
                    .filter(|(_, &m)| m)
                    .map(|(s, _)| (target[s * l + i] as f64, pred[s * l + i]))
                    .collect();
                r_squared(&pairs)
            })
            .collect()
    }

    /// The share of `div` (already scaled by λ) beside the standardized `adv`.
    pub fn share(adv: &[f64], div: &[f64]) -> Option<f64> {
        let n = adv.len() as f64;
        if adv.is_empty() {
            return None;
        }
        let mean = adv.iter().sum::<f64>() / n;
        let sd = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n).sqrt();
        let quality = adv
            .iter()
            .map(|a| ((a - mean) / (sd + 1e-8)).abs())
            .sum::<f64>()
            / n;
        let push = div.iter().map(|d| d.abs()).sum::<f64>() / n;
        (quality + push > 0.0).then(|| push / (quality + push))
    }

    /// Appends `bd_r2[i]` (where defined) and `div_share` to `losses`.
    pub fn add_to(&self, losses: &mut Losses) {
        for (i, r2) in self.bd_r2.iter().enumerate() {
            if let Some(v) = r2 {
                losses.add(
                    crate::train::backbone::loss_name(&format!("bd_r2[{i}]")),
                    *v,
                );
            }
        }
        if let Some(s) = self.div_share {
            losses.add("div_share", s);
        }
    }
}

/// Whether each sample's episode ends at or after it within the rollout:
/// `ends` time-major, `e` envs, `t` steps.
pub fn ends_inside(ends: &[bool], e: usize, t: usize) -> Vec<bool> {
    let mut out = vec![false; e * t];
    for k in 0..e {
        let mut seen = false;
        for s in (0..t).rev() {
            seen |= ends[s * e + k];
            out[s * e + k] = seen;
        }
    }
    out
}

/// 1 − SSE/SST over (target, prediction) pairs; `None` when undefined.
fn r_squared(pairs: &[(f64, f64)]) -> Option<f64> {
    if pairs.len() < 2 {
        return None;
    }
    let mean = pairs.iter().map(|p| p.0).sum::<f64>() / pairs.len() as f64;
    let sst: f64 = pairs.iter().map(|p| (p.0 - mean).powi(2)).sum();
    let sse: f64 = pairs.iter().map(|p| (p.0 - p.1).powi(2)).sum();
    (sst > 1e-12 * pairs.len() as f64).then(|| 1.0 - sse / sst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r2_is_one_for_a_perfect_prediction_and_zero_for_the_mean() {
        let target = [1.0f32, 2.0, 3.0, 4.0];
        let mc = [true; 4];
        let exact = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(
            PushDiagnostics::r2(&exact, &target, &mc, 1),
            vec![Some(1.0)]
        );
        let mean = [2.5; 4];
        assert_eq!(PushDiagnostics::r2(&mean, &target, &mc, 1), vec![Some(0.0)]);
        // Only the finished samples count; a constant target has no R².
        let mc = [true, false, false, false];
        assert_eq!(PushDiagnostics::r2(&mean, &target, &mc, 1), vec![None]);
        assert_eq!(
            PushDiagnostics::r2(&mean, &[3.0; 4], &[true; 4], 1),
            vec![None]
        );
    }

    #[test]
    fn r2_reads_each_bd_entry_of_its_own() {
        // Two entries, interleaved per sample: the first exact, the second off by 1.
        let target = [0.0f32, 0.0, 1.0, 2.0, 2.0, 4.0];
        let pred = [0.0, 1.0, 1.0, 3.0, 2.0, 5.0];
        let r2 = PushDiagnostics::r2(&pred, &target, &[true; 3], 2);
        assert_eq!(r2[0], Some(1.0));
        // SST = 8 (mean 2), SSE = 3.
        assert!((r2[1].unwrap() - (1.0 - 3.0 / 8.0)).abs() < 1e-12);
    }

    #[test]
    fn share_is_lambda_over_one_plus_lambda_for_matched_shapes() {
        let adv = [1.0, -1.0, 1.0, -1.0];
        let div: Vec<f64> = adv.iter().map(|a| 0.5 * a).collect();
        let s = PushDiagnostics::share(&adv, &div).unwrap();
        assert!((s - 0.5 / 1.5).abs() < 1e-6);
        assert_eq!(PushDiagnostics::share(&adv, &[0.0; 4]), Some(0.0));
    }

    #[test]
    fn ends_inside_marks_samples_before_an_end() {
        // 2 envs, 3 steps; env 0 ends at step 1, env 1 never.
        let ends = [false, false, true, false, false, false];
        assert_eq!(
            ends_inside(&ends, 2, 3),
            vec![true, false, true, false, false, false]
        );
    }
}
