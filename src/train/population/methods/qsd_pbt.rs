//! QSD-PBT (paper section 3, Algorithm 1): each round, agent j's policy
//! loss gains λ_j · ⟨∂f/∂B̂_j, B̂_θ⟩ through its BD estimator (V_B's
//! diversity advantage under PPO, Q_B's eq. 8 under TD3), with λ_j from
//! eq. 9 and ∂f/∂B̂ at the monitor's running BDs.

use super::{Begin, PopulationMethod};
use crate::train::backbone::{DiversitySignal, Needs, PolicyTerm};
use crate::train::config::LambdaConfig;
use crate::train::TrainError;

/// λ (`lambda:`) and this round's per-agent weights and signals.
pub struct QsdPbt {
    settings: LambdaConfig,
    lambdas: Vec<f64>,
    /// `None` for an agent with λ_j = 0 or before there is a gradient.
    signals: Vec<Option<DiversitySignal>>,
}

impl QsdPbt {
    pub fn new(settings: LambdaConfig) -> QsdPbt {
        QsdPbt {
            settings,
            lambdas: Vec::new(),
            signals: Vec::new(),
        }
    }
}

impl PopulationMethod for QsdPbt {
    fn needs(&self) -> Needs {
        Needs { bd_estimator: true }
    }

    fn begin_round(&mut self, round: &Begin) -> Result<(), TrainError> {
        let s = &self.settings;
        self.lambdas = lambdas(
            s.lambda0.0,
            s.t0.0,
            round.steps as f64,
            round.returns,
            s.adaptive,
        );
        self.signals = self
            .lambdas
            .iter()
            .enumerate()
            .map(|(j, &lambda)| match round.div_grad {
                Some(g) if lambda > 0.0 => Some(DiversitySignal {
                    lambda,
                    grad: g.row(j).to_vec(),
                }),
                _ => None,
            })
            .collect();
        Ok(())
    }

    fn terms(&self, j: usize) -> Vec<PolicyTerm<'_>> {
        self.signals[j].iter().map(PolicyTerm::BdGradient).collect()
    }

    fn report(&self, line: &mut serde_json::Map<String, serde_json::Value>) {
        line.insert("lambda".into(), serde_json::json!(self.lambdas));
    }

    fn progress(&self) -> String {
        let mean = self.lambdas.iter().sum::<f64>() / self.lambdas.len().max(1) as f64;
        format!("λ {mean:.3}")
    }
}

/// λ_j for every agent at agent step `t` (paper eq. 9):
/// `λ_j = λ0 · exp(−(t/t0) · max_k R_k / R_j)` when `adaptive`, else
/// `λ0 · exp(−t/t0)`.
///
/// **R ≤ 0.** The paper assumes R ≥ 0. Here the returns are first shifted by
/// the population minimum when that is negative, `R'_k = R_k − min(0, min_k R_k)`,
/// so the worst agent sits at R' = 0 and the ratios stay ≥ 1 (non-negative
/// returns are used unchanged: the paper's formula). Then:
/// * every R' = 0 (all agents equal, e.g. at the start): ratio 1, the plain decay;
/// * R'_j = 0 < max R': ratio +∞, so λ_j = 0 for t > 0 — the worst agent
///   trains for quality only, the limit of the paper's rule as R_j → 0⁺;
/// * t = 0: λ_j = λ0 for every agent (0 · ∞ is taken as 0).
///
/// Shifting keeps the paper's ordering (better agents get larger λ) and is
/// the identity on the domain the paper defines; treating R_j → ε instead
/// would make λ depend on an arbitrary ε.
pub fn lambdas(lambda0: f64, t0: f64, t: f64, returns: &[f64], adaptive: bool) -> Vec<f64> {
    let decay = t / t0;
    if !adaptive || decay == 0.0 {
        return vec![lambda0 * (-decay).exp(); returns.len()];
    }
    let min = returns.iter().copied().fold(f64::INFINITY, f64::min);
    let shift = if min < 0.0 { -min } else { 0.0 };
    let shifted: Vec<f64> = returns.iter().map(|r| r + shift).collect();
    let max = shifted.iter().copied().fold(0.0, f64::max);
    shifted
        .iter()
        .map(|&r| {
            let ratio = if max <= 0.0 {
                1.0
            } else if r <= 0.0 {
                f64::INFINITY
            } else {
                max / r
            };
            lambda0 * (-decay * ratio).exp()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambda_follows_eq9() {
        let l = lambdas(0.1, 100.0, 50.0, &[10.0, 5.0], true);
        assert!((l[0] - 0.1 * (-0.5f64).exp()).abs() < 1e-12);
        assert!((l[1] - 0.1 * (-1.0f64).exp()).abs() < 1e-12);
        // Better agents keep more diversity weight.
        assert!(l[0] > l[1]);
        // t = 0: λ0 everywhere; decays to 0.
        assert_eq!(lambdas(0.1, 100.0, 0.0, &[10.0, 0.0], true), vec![0.1, 0.1]);
        let late = lambdas(0.1, 100.0, 1e5, &[10.0, 5.0], true);
        assert!(late.iter().all(|&x| x < 1e-12));
    }

    #[test]
    fn lambda_plain_decay_ignores_returns() {
        let l = lambdas(0.2, 10.0, 10.0, &[1.0, 100.0, -3.0], false);
        for x in l {
            assert!((x - 0.2 * (-1.0f64).exp()).abs() < 1e-12);
        }
    }

    #[test]
    fn lambda_nonpositive_returns() {
        // Shifted by the minimum: [-2, 0, 2] -> [0, 2, 4].
        let l = lambdas(1.0, 1.0, 1.0, &[-2.0, 0.0, 2.0], true);
        assert_eq!(l[0], 0.0);
        assert!((l[1] - (-2.0f64).exp()).abs() < 1e-12);
        assert!((l[2] - (-1.0f64).exp()).abs() < 1e-12);
        // All equal (all zero, or all equal negative): the plain decay.
        for r in [[0.0, 0.0], [-1.0, -1.0]] {
            let l = lambdas(1.0, 1.0, 1.0, &r, true);
            assert!(l.iter().all(|&x| (x - (-1.0f64).exp()).abs() < 1e-12));
        }
        // Zero return among positive ones: no diversity for that agent.
        let l = lambdas(1.0, 1.0, 0.5, &[0.0, 3.0], true);
        assert_eq!(l[0], 0.0);
        assert!(l.iter().all(|x| x.is_finite()));
    }
}
