//! QSD-PBT (paper section 3, Algorithm 1): each round, agent j's policy
//! loss gains λ_j · ⟨∂f/∂B̂_j, B̂_θ⟩ through its BD estimator (V_B's
//! diversity advantage under PPO, Q_B's eq. 8 under TD3), with λ_j from
//! eq. 9 and ∂f/∂B̂ at the monitor's running BDs — against the population
//! (the paper) or also against the archive at the agent's quality level
//! (`lambda.target: archive`, [`super::quality_target`]). With
//! `lambda.exploit` it also runs PBT's exploit and explore ([`Pbt`]) at
//! each round's end, beyond the paper.

use super::pbt::Pbt;
use super::quality_target::ArchivedBds;
use super::{After, Begin, PopulationMethod, Saved};
use crate::train::backbone::{DiversitySignal, Needs, PolicyTerm};
use crate::train::config::{DiversityTarget, LambdaConfig};
use crate::train::TrainError;
use candle_core::{Device, Tensor};
use std::collections::HashMap;

/// The resume state's tensor of the archived BDs (`target: archive`).
pub const ARCHIVE_TENSOR: &str = "qsd_pbt.archive";

/// λ (`lambda:`) and this round's per-agent weights and signals.
pub struct QsdPbt {
    settings: LambdaConfig,
    /// t0 in agent env steps (`t0`, or `t0_budget` × total_steps).
    t0: f64,
    lambdas: Vec<f64>,
    /// `None` for an agent with λ_j = 0 or before there is a gradient.
    signals: Vec<Option<DiversitySignal>>,
    /// Every archive point's evaluations (`target: archive` only).
    archive: ArchivedBds,
    /// PBT's exploitation (`lambda.exploit` only).
    exploit: Option<Pbt>,
}

impl QsdPbt {
    pub fn new(settings: LambdaConfig, total_steps: u64, exploit: Option<Pbt>) -> QsdPbt {
        QsdPbt {
            t0: settings.t0_for(total_steps),
            settings,
            lambdas: Vec::new(),
            signals: Vec::new(),
            archive: ArchivedBds::default(),
            exploit,
        }
    }

    /// λ_j at agent step `steps`: eq. 9's schedule, opened per agent by
    /// `quality_gate` when set.
    fn round_lambdas(&self, steps: u64, returns: &[f64]) -> Vec<f64> {
        let s = &self.settings;
        let mut out = lambdas(s.lambda0.0, self.t0, steps as f64, returns, s.adaptive);
        if let Some(gate) = s.quality_gate {
            let open = quality_gate(gate.0, returns);
            out.iter_mut().zip(open).for_each(|(l, g)| *l *= g);
        }
        out
    }

    /// Per agent, ∂Div/∂B̂_j for this round's target (`None`: no signal).
    fn gradients(&self, round: &Begin) -> Result<Vec<Option<Vec<f64>>>, TrainError> {
        let Some(g) = round.div_grad else {
            return Ok(vec![None; round.returns.len()]);
        };
        match self.settings.target {
            DiversityTarget::Population => {
                Ok((0..g.rows()).map(|j| Some(g.row(j).to_vec())).collect())
            }
            DiversityTarget::Archive => self
                .archive
                .gradients(
                    round.measure,
                    round.bds,
                    round.returns,
                    self.settings.quality_window.0,
                )
                .map_err(TrainError::Internal),
        }
    }
}

impl PopulationMethod for QsdPbt {
    fn needs(&self) -> Needs {
        Needs { bd_estimator: true }
    }

    fn begin_round(&mut self, round: &Begin) -> Result<(), TrainError> {
        self.lambdas = self.round_lambdas(round.steps, round.returns);
        let grads = self.gradients(round)?;
        self.signals = self
            .lambdas
            .iter()
            .zip(grads)
            .map(|(&lambda, grad)| match grad {
                Some(grad) if lambda > 0.0 => Some(DiversitySignal { lambda, grad }),
                _ => None,
            })
            .collect();
        Ok(())
    }

    fn terms(&self, j: usize) -> Vec<PolicyTerm<'_>> {
        self.signals[j].iter().map(PolicyTerm::BdGradient).collect()
    }

    fn end_round(&mut self, round: &mut After) -> Result<(), TrainError> {
        match &mut self.exploit {
            Some(pbt) => pbt.end_round(round),
            None => Ok(()),
        }
    }

    fn report(&self, line: &mut serde_json::Map<String, serde_json::Value>) {
        line.insert("lambda".into(), serde_json::json!(self.lambdas));
        if let Some(pbt) = &self.exploit {
            pbt.report(line);
        }
    }

    fn progress(&self) -> String {
        let mean = self.lambdas.iter().sum::<f64>() / self.lambdas.len().max(1) as f64;
        format!("λ {mean:.3}")
    }

    fn archived(&mut self, evals: &[(f64, Vec<f64>)]) {
        if self.settings.target == DiversityTarget::Archive {
            self.archive.push_point(evals);
        }
    }

    fn save(&self) -> Result<Saved, TrainError> {
        let rows = self.archive.to_rows();
        let mut saved = match &self.exploit {
            Some(pbt) => pbt.save()?,
            None => Saved::default(),
        };
        if let Some(width) = rows.first().map(Vec::len) {
            let flat: Vec<f64> = rows.concat();
            let t = Tensor::from_vec(flat, (rows.len(), width), &Device::Cpu)
                .map_err(|e| TrainError::Internal(e.to_string()))?;
            saved.tensors.push((ARCHIVE_TENSOR.to_string(), t));
        }
        Ok(saved)
    }

    fn restore(
        &mut self,
        scalars: &serde_json::Map<String, serde_json::Value>,
        tensors: &HashMap<String, Tensor>,
    ) -> Result<(), String> {
        if let Some(pbt) = &mut self.exploit {
            pbt.restore(scalars, tensors)?;
        }
        let Some(t) = tensors.get(ARCHIVE_TENSOR) else {
            return Ok(());
        };
        let rows = t
            .to_dtype(candle_core::DType::F64)
            .and_then(|t| t.to_vec2::<f64>())
            .map_err(|e| format!("`{ARCHIVE_TENSOR}`: {e}"))?;
        self.archive =
            ArchivedBds::from_rows(rows).map_err(|e| format!("`{ARCHIVE_TENSOR}`: {e}"))?;
        Ok(())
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
    let shifted = shifted(returns);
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

/// The returns shifted by the population minimum when that is negative
/// (`R'_k = R_k − min(0, min_k R_k)`), as eq. 9 is applied here.
fn shifted(returns: &[f64]) -> Vec<f64> {
    let min = returns.iter().copied().fold(f64::INFINITY, f64::min);
    let shift = if min < 0.0 { -min } else { 0.0 };
    returns.iter().map(|r| r + shift).collect()
}

/// Per agent, how far `lambda.quality_gate` opens its push: 1 when its
/// running return is at least `gate` × the best agent's, 0 at or below
/// `(2·gate − 1)` × it, linear between — a ramp one gate-gap wide under the
/// gate (0.9: full from 90 % of the best, none below 80 %). Returns are
/// shifted as in [`lambdas`] (the worst agent at 0 when any is negative);
/// with no positive best every agent is open.
pub fn quality_gate(gate: f64, returns: &[f64]) -> Vec<f64> {
    let shifted = shifted(returns);
    let best = shifted.iter().copied().fold(0.0, f64::max);
    let width = (1.0 - gate) * best;
    shifted
        .iter()
        .map(|&r| {
            let below = gate * best - r;
            match (best > 0.0, width > 0.0) {
                (false, _) => 1.0,
                (true, false) => f64::from(below <= 0.0),
                (true, true) => (1.0 - below / width).clamp(0.0, 1.0),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quality_gate_opens_near_the_best() {
        let g = quality_gate(0.9, &[100.0, 95.0, 90.0, 85.0, 80.0, 10.0]);
        let want = [1.0, 1.0, 1.0, 0.5, 0.0, 0.0];
        assert!(
            g.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{g:?}"
        );
        // Negative returns are shifted: [-10, 0, 10] -> [0, 10, 20].
        let g = quality_gate(0.9, &[-10.0, 0.0, 10.0]);
        assert_eq!(g, vec![0.0, 0.0, 1.0]);
        // No positive best (the start, or all equal): every agent open.
        assert_eq!(quality_gate(0.9, &[0.0, 0.0]), vec![1.0, 1.0]);
        assert_eq!(quality_gate(0.9, &[-3.0, -3.0]), vec![1.0, 1.0]);
        // Gate 1: only the best; gate 0: everyone at or above 0.
        assert_eq!(quality_gate(1.0, &[4.0, 3.9]), vec![1.0, 0.0]);
        assert_eq!(quality_gate(0.0, &[4.0, 0.0]), vec![1.0, 1.0]);
    }

    #[test]
    fn the_quality_gate_scales_each_agents_lambda() {
        let settings = LambdaConfig {
            quality_gate: Some(crate::train::config::Unit(0.9)),
            adaptive: false,
            ..LambdaConfig::default()
        };
        let m = QsdPbt::new(settings.clone(), 1000, None);
        let returns = [100.0, 85.0, 50.0];
        let plain = lambdas(0.1, m.t0, 300.0, &returns, false);
        let got = m.round_lambdas(300, &returns);
        let want = [plain[0], plain[1] * 0.5, 0.0];
        assert!(
            got.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{got:?}"
        );
        // Without the gate, eq. 9's schedule alone.
        let open = QsdPbt::new(
            LambdaConfig {
                quality_gate: None,
                ..settings
            },
            1000,
            None,
        );
        assert_eq!(open.round_lambdas(300, &returns), plain);
    }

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

    #[test]
    fn t0_budget_states_the_decay_relative_to_the_run() {
        use crate::train::config::PosF;
        let mut s = LambdaConfig::default();
        assert_eq!(s.t0_for(1000), s.t0.0);
        s.t0_budget = Some(PosF(0.5));
        assert_eq!(s.t0_for(1000), 500.0);
        assert_eq!(QsdPbt::new(s, 40_000, None).t0, 20_000.0);
    }

    #[test]
    fn the_archive_target_keeps_its_archive_across_a_resume() {
        let settings = LambdaConfig {
            target: DiversityTarget::Archive,
            ..LambdaConfig::default()
        };
        let mut a = QsdPbt::new(settings.clone(), 1000, None);
        a.archived(&[(3.0, vec![0.5, 1.0]), (-1.0, vec![0.0, 0.25])]);
        a.archived(&[(4.0, vec![0.75, 1.0]), (0.0, vec![0.5, 0.25])]);
        let saved = a.save().unwrap();
        let tensors: HashMap<String, Tensor> = saved.tensors.into_iter().collect();
        let mut b = QsdPbt::new(settings, 1000, None);
        b.restore(&saved.scalars, &tensors).unwrap();
        assert_eq!(b.archive, a.archive);
        assert_eq!(b.archive.records.len(), 4);
        // The paper's target keeps nothing.
        let mut p = QsdPbt::new(LambdaConfig::default(), 1000, None);
        p.archived(&[(3.0, vec![0.5, 1.0])]);
        assert!(p.save().unwrap().tensors.is_empty());
    }
}
