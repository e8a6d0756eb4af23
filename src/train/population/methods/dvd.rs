//! DvD (Parker-Holder et al., NeurIPS 2020) as a population step
//! (`method: dvd`): each round every agent's behavioural embedding is its
//! policy on one shared batch of probe states (`Backbone::embed`), drawn
//! seeded from the states the population visited in the previous round;
//! the diversity is log det K of the squared-exponential kernel matrix
//! over the N embeddings (`diversity::kernel`). The round hands every
//! backbone the probes, all N embeddings and the bandwidth
//! (`backbone::EmbeddingPush` with [`LogDetKernel`] as its objective); at
//! each policy step the backbone computes
//! ∂ log det K / ∂e_j in f64 at its current embedding (the others' as the
//! round began) and adds `−factor · <∂ log det K / ∂e_j, e_j(θ)>` to its
//! policy loss, so agent j's gradient is exactly
//! `−factor · ∂ log det K / ∂θ_j` through its own policy
//! (docs/training.md says what the DvD paper leaves open).
//!
//! Why log det and not det: det K of N agents is a product of N
//! eigenvalues in (0, N], so it and its gradient vanish exponentially as
//! the population grows or as any two agents come close, and its scale
//! changes with N; log det is the same objective's logarithm (same
//! maximizer), additive over eigenvalues, and its gradient K⁻¹ does not
//! vanish. Its one hazard, an exploding K⁻¹ when K is nearly singular, is
//! kept away by the median-heuristic length scale (two agents a median
//! distance apart have k = e^{−1/2}, whatever the scale of the actions) and
//! a small jitter on the diagonal.

use super::{After, Begin, PopulationMethod, Saved};
use crate::diversity::kernel::{bandwidth, grad_of, log_det_and_grad};
use crate::seeded::{rng_for, stream};
use crate::train::backbone::{Backbone, EmbeddingObjective, EmbeddingPush, PolicyTerm};
use crate::train::config::Dvd as DvdSettings;
use crate::train::nn::Result as NetResult;
use crate::train::population::ranks::Ranks;
use crate::train::TrainError;
use candle_core::{Device, Tensor};
use rand::Rng;
use std::collections::HashMap;
use std::sync::Arc;

/// The name of the probe batch in the resume state's tensors.
pub const PROBES_TENSOR: &str = "dvd.probes";

/// `method: dvd`: its settings, the probe states for the next round and
/// this round's push.
pub struct Dvd {
    settings: DvdSettings,
    seed: u64,
    /// Observation width.
    width: usize,
    /// Probe observations, row-major (empty before the first round).
    probes: Vec<f32>,
    /// `None` before the first probes, or when the kernel has no scale.
    round: Option<DvdRound>,
}

/// One round's DvD inputs: the probes, the kernel over every agent's
/// embedding on them and log det K at those embeddings.
struct DvdRound {
    probes: Vec<f32>,
    n: usize,
    objective: Arc<LogDetKernel>,
    log_det: f64,
}

/// DvD's objective: log det K of the squared-exponential kernel
/// k(x, y) = exp(−‖x − y‖² / h) over the agents' embeddings as the round
/// began (`Backbone::embed`'s layout, agent order), one agent's taken at
/// its current policy.
pub struct LogDetKernel {
    pub embeddings: Vec<Vec<f64>>,
    /// h, fixed for the round.
    pub bandwidth: f64,
}

impl EmbeddingObjective for LogDetKernel {
    fn grad_at(&self, agent: usize, own: &[f64]) -> NetResult<Vec<f64>> {
        grad_of(&self.embeddings, agent, own, self.bandwidth).ok_or_else(|| {
            candle_core::Error::Msg(
                "DvD's kernel matrix is not positive definite (a non-finite action?)".into(),
            )
        })
    }
}

impl PopulationMethod for Dvd {
    fn begin_round(&mut self, round: &Begin) -> Result<(), TrainError> {
        self.round = self.next_round(round.agents, round.ranks)?;
        Ok(())
    }

    fn terms(&self, j: usize) -> Vec<PolicyTerm<'_>> {
        let Some(r) = &self.round else {
            return Vec::new();
        };
        vec![PolicyTerm::Embedding(EmbeddingPush {
            probes: &r.probes,
            n: r.n,
            agent: j,
            factor: self.settings.factor,
            objective: r.objective.clone(),
        })]
    }

    fn picks(&self, j: usize, n: usize, iteration: u64, steps: usize, envs: usize) -> Vec<usize> {
        self.picks_of(j, n, iteration, steps, envs)
    }

    fn end_round(&mut self, round: &mut After) -> Result<(), TrainError> {
        self.set_probes(&round.picked);
        Ok(())
    }

    fn report(&self, line: &mut serde_json::Map<String, serde_json::Value>) {
        let log_det = self.round.as_ref().map(|r| r.log_det);
        line.insert("dvd".into(), serde_json::json!({ "log_det": log_det }));
    }

    fn progress(&self) -> String {
        match &self.round {
            Some(r) => format!("log det K {:.3}", r.log_det),
            None => String::new(),
        }
    }

    fn save(&self) -> Result<Saved, TrainError> {
        let probes = self
            .probes_tensor()
            .map_err(|e| TrainError::Internal(e.to_string()))?;
        Ok(Saved {
            scalars: serde_json::Map::new(),
            tensors: probes
                .into_iter()
                .map(|t| (PROBES_TENSOR.to_string(), t))
                .collect(),
        })
    }

    fn restore(
        &mut self,
        _scalars: &serde_json::Map<String, serde_json::Value>,
        tensors: &HashMap<String, Tensor>,
    ) -> Result<(), String> {
        match tensors.get(PROBES_TENSOR) {
            Some(t) => self.load_probes(t),
            None => Ok(()),
        }
    }
}

impl Dvd {
    pub fn new(settings: DvdSettings, seed: u64, width: usize) -> Dvd {
        Dvd {
            settings,
            seed,
            width,
            probes: Vec::new(),
            round: None,
        }
    }

    /// Probe states held.
    pub fn rows(&self) -> usize {
        self.probes.len() / self.width.max(1)
    }

    /// Which of agent `j`'s states in round `iteration` (`steps` vector
    /// steps of `envs` envs, index `t · envs + k`) join the next probe
    /// batch: ⌈probe_states / N⌉ drawn uniformly with replacement from its
    /// own stream, sorted. The agents' picks together (in agent order, cut
    /// to `probe_states`) are the batch, so every agent's recent experience
    /// is in it.
    fn picks_of(
        &self,
        j: usize,
        n: usize,
        iteration: u64,
        steps: usize,
        envs: usize,
    ) -> Vec<usize> {
        let total = (steps * envs) as u64;
        let m = self.settings.probe_states.div_ceil(n.max(1));
        let mut rng = rng_for(self.seed, &[stream::DVD_PICKS, j as u64, iteration]);
        let mut picks: Vec<usize> = (0..m).map(|_| (rng.next_u64() % total) as usize).collect();
        picks.sort_unstable();
        picks
    }

    /// The next probe batch from every agent's picked observations (all
    /// N, in agent order, as the round's all-gather brings them:
    /// `Ranks::all_gather_round`; f64 as exchanged, exact for f32).
    fn set_probes(&mut self, gathered: &[Vec<f64>]) {
        let cap = self.settings.probe_states * self.width;
        self.probes = gathered
            .iter()
            .flatten()
            .map(|&x| x as f32)
            .take(cap)
            .collect();
    }

    /// The probe batch as a resume-state tensor (`None` when empty).
    fn probes_tensor(&self) -> NetResult<Option<Tensor>> {
        if self.probes.is_empty() {
            return Ok(None);
        }
        Tensor::from_vec(self.probes.clone(), (self.rows(), self.width), &Device::Cpu).map(Some)
    }

    /// Restores the probe batch from a resume state's tensor.
    fn load_probes(&mut self, t: &Tensor) -> Result<(), String> {
        let dims = t.dims().to_vec();
        if dims.len() != 2 || dims[1] != self.width {
            return Err(format!(
                "`{PROBES_TENSOR}` has shape {dims:?}, expected [_, {}] (the observation width)",
                self.width
            ));
        }
        self.probes = t
            .flatten_all()
            .and_then(|x| x.to_vec1::<f32>())
            .map_err(|e| format!("`{PROBES_TENSOR}`: {e}"))?;
        Ok(())
    }

    /// Every agent's embedding on the probe batch, on every rank: this
    /// rank's agents embed, then one all-gather (`Ranks::all_gather`).
    fn embeddings(
        &self,
        local: &[Box<dyn Backbone>],
        ranks: &Ranks,
    ) -> Result<Vec<Vec<f64>>, TrainError> {
        let rows = self.rows();
        let mine = local
            .iter()
            .map(|a| {
                a.embed(&self.probes, rows)
                    .map(|e| e.into_iter().map(f64::from).collect::<Vec<f64>>())
            })
            .collect::<NetResult<Vec<_>>>()
            .map_err(|e| TrainError::Internal(format!("DvD embedding: {e}")))?;
        ranks.all_gather(&mine)
    }

    /// This round's push (the probe batch moves into it): `None` before the
    /// first probes, or when the embeddings are all equal (the kernel has
    /// no scale).
    fn next_round(
        &mut self,
        local: &[Box<dyn Backbone>],
        ranks: &Ranks,
    ) -> Result<Option<DvdRound>, TrainError> {
        if self.probes.is_empty() {
            return Ok(None);
        }
        let embeddings = self.embeddings(local, ranks)?;
        if let Some(j) = embeddings
            .iter()
            .position(|e| e.iter().any(|x| !x.is_finite()))
        {
            return Err(TrainError::Diverged(format!(
                "agent {j}'s DvD embedding (its policy on the probe states) is not finite; \
                 lower `dvd.factor` and start a new run"
            )));
        }
        let Some(h) = bandwidth(&embeddings, self.settings.length_scale) else {
            return Ok(None);
        };
        let (log_det, _) = log_det_and_grad(&embeddings, h).ok_or_else(|| {
            TrainError::Diverged(
                "DvD's kernel matrix over the agents' embeddings is not positive definite \
                 (non-finite actions?); lower `dvd.factor` or set `dvd.length_scale`"
                    .into(),
            )
        })?;
        Ok(Some(DvdRound {
            n: self.rows(),
            probes: std::mem::take(&mut self.probes),
            objective: Arc::new(LogDetKernel {
                embeddings,
                bandwidth: h,
            }),
            log_det,
        }))
    }
}
