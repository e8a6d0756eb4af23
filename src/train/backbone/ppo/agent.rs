//! One agent of the population: its networks (policy, value V, BD estimator
//! V_B), its optimizer, and the PPO update with the diversity term.
//!
//! The policy loss uses the advantage
//! `A = norm(A_R) + λ_j · D`, `D = Σ_i (∂f/∂B_i) Â_{B_i}`, where `norm(A_R)`
//! is A_R standardized per mini-batch (`ppo.normalize_advantages`) and D is
//! divided by its standard deviation over the rollout
//! (`lambda.normalize_diversity`), so that λ_j is the ratio of the diversity
//! signal to the quality signal whatever the scale of the BDs (docs/training.md).
//! With `ppo.action_gradient: exact | both` the spec's exact direct push
//! ([`super::exact`]) joins (or replaces) V_B's.

use super::diagnostics::{ends_inside, PushDiagnostics};
use super::exact::{population_sd, Effect, ExactPush};
use super::nets::{AgentShape, NatureCnn, Net, NetKind, NATURE_FEATURES};
use super::returns::gae;
pub use super::rollout::{ActValues, Rollout};
use crate::train::backbone::{ActSpace, Actor, DiversitySignal, EmbeddingPush, Losses};
use crate::train::config::{BdCredit, BdEstimatorConfig, PpoConfig};
use crate::train::nn::{normal, Adam, Result};
use crate::train::sensitivity::step::spread;
use candle_core::{DType, Device, Tensor, Var, D};
use rand::rngs::ChaCha8Rng;
use rand::Rng;

/// What acting gives per state: the env actions, the stored action values
/// (discrete ids or raw Gaussian samples) and their log-probability.
pub type Sampled = (Vec<crate::env::Action>, Vec<f32>, Vec<f32>);

pub struct Agent {
    /// The CNN under every head when the agent shares one
    /// (`NetKind::NatureCnn { shared: true }`); the nets are then heads on
    /// its features.
    pub trunk: Option<NatureCnn>,
    pub policy: Net,
    /// Gaussian log σ per action dimension (continuous only).
    pub log_std: Option<Var>,
    pub value: Net,
    pub bd_est: Net,
    pub opt: Adam,
    /// Perturbed by PBT.
    pub entropy_coef: f64,
    pub dims: AgentShape,
}

/// What one PPO update reads besides the rollout.
#[derive(Debug, Clone)]
pub struct PpoParams {
    pub ppo: PpoConfig,
    pub bd: BdEstimatorConfig,
    /// `lambda.normalize_diversity`: D / std(D) in the advantage.
    pub normalize_diversity: bool,
}

/// Sample `at`'s BD reward for entry `i` under `bd_estimator.credit`: the
/// final BD at an episode's last step (terminal), or the step's change of
/// the BD so far (dense; `Rollout::bd_reward`, checked when recorded).
fn bd_reward(ro: &Rollout, params: &PpoParams, at: usize, i: usize) -> f64 {
    let row = match params.bd.credit {
        BdCredit::Terminal => &ro.final_bd[at],
        BdCredit::Dense => &ro.bd_reward[at],
    };
    row.get(i).copied().unwrap_or(0.0)
}

/// PPO's losses in `metrics.jsonl`'s order.
const LOSS_NAMES: [&str; 6] = ["policy", "value", "bd", "entropy", "approx_kl", "guidance"];

/// One mini-batch's losses as tensors (their values are read after the
/// step) and the imitation loss's value (`None` when not guided).
struct LossParts {
    policy: Tensor,
    value: Tensor,
    bd: Tensor,
    entropy: Tensor,
    approx_kl: Tensor,
    guidance: Option<f64>,
}

impl LossParts {
    /// By name, in [`LOSS_NAMES`]' order (guidance 0 when not guided).
    fn values(&self) -> Result<[(&'static str, f64); 6]> {
        let f = |t: &Tensor| -> Result<f64> { Ok(t.to_scalar::<f32>()? as f64) };
        Ok([
            ("policy", f(&self.policy)?),
            ("value", f(&self.value)?),
            ("bd", f(&self.bd)?),
            ("entropy", f(&self.entropy)?),
            ("approx_kl", f(&self.approx_kl)?),
            ("guidance", self.guidance.unwrap_or(0.0)),
        ])
    }
}

/// One mini-batch of the rollout, as the loss reads it.
struct MiniBatch {
    obs: Tensor,
    actions: Tensor,
    old_logp: Tensor,
    /// A_R (normalized) + the diversity advantage, per sample.
    advantages: Tensor,
    returns: Tensor,
    feats: Option<Tensor>,
    /// The rollout samples it holds.
    rows: Vec<usize>,
    bd_targets: Tensor,
    /// The guide's outputs on these states (when guided).
    guide_targets: Option<Tensor>,
}

/// The update's per-sample targets from the rollout (`Agent::advantages`).
pub struct Targets {
    pub adv: Vec<f64>,
    pub ret: Vec<f64>,
    /// The diversity advantage added to A_R.
    pub div: Vec<f64>,
    /// L BD targets per sample.
    pub bd: Vec<f32>,
    /// V_B's accuracy and the push's share (`metrics.jsonl`'s losses).
    pub diag: PushDiagnostics,
}

/// The round's guide (`backbone::Guide`, `guidance:` in the config)
/// evaluated once per update: its weight and its policy's outputs (logits,
/// or Gaussian means) on this rollout's states, which every mini-batch
/// gathers its rows from.
pub struct GuideTargets {
    pub coef: f64,
    /// Time-major like the rollout's `obs`, [`Agent::policy_width`] per state.
    pub targets: Vec<f32>,
}

fn cpu() -> Device {
    Device::Cpu
}

/// A tensor's entries as f64, row-major.
fn to_f64(t: &Tensor) -> Result<Vec<f64>> {
    Ok(t.flatten_all()?
        .to_vec1::<f32>()?
        .into_iter()
        .map(f64::from)
        .collect())
}

fn tensor(data: Vec<f32>, rows: usize, cols: usize) -> Result<Tensor> {
    Tensor::from_vec(data, (rows, cols), &cpu())
}

const LN_2PI: f64 = 1.837_877_066_409_345_5;

impl Agent {
    pub fn new(dims: AgentShape, ppo: &PpoConfig, rng: &mut ChaCha8Rng) -> Result<Agent> {
        let width = dims.space.width();
        // On the CNN, the policy and value heads are linear on its 512
        // features (Mnih et al. 2015); the BD estimator's head is the MLP on
        // [512 features, encoder features].
        let pv_hidden: &[usize] = match dims.kind {
            NetKind::Mlp => &dims.hidden,
            NetKind::NatureCnn { .. } => &[],
        };
        let (trunk, k, o) = match dims.kind {
            NetKind::NatureCnn {
                frame,
                shared: true,
            } => (
                Some(NatureCnn::new(frame, rng)?),
                NetKind::Mlp,
                NATURE_FEATURES,
            ),
            kind => (None, kind, dims.obs),
        };
        let policy = Net::new(k, o, 0, pv_hidden, width, dims.act, 0.01, rng)?;
        let value = Net::new(k, o, 0, pv_hidden, 1, dims.act, 1.0, rng)?;
        let bd_est = Net::new(
            k,
            o,
            dims.feats,
            &dims.bd_hidden,
            dims.bds,
            dims.bd_act,
            1.0,
            rng,
        )?;
        let log_std = match dims.space {
            ActSpace::Continuous { .. } => Some(Var::from_tensor(
                &(Tensor::ones(width, DType::F32, &cpu())? * ppo.init_log_std)?,
            )?),
            ActSpace::Discrete(_) => None,
        };
        let mut agent = Agent {
            trunk,
            policy,
            log_std,
            value,
            bd_est,
            opt: Adam::new(Vec::new(), ppo.learning_rate.0, ppo.adam_eps.0)?,
            entropy_coef: ppo.entropy_coef.0,
            dims,
        };
        // One optimizer over every parameter, in checkpoint order.
        agent.opt = Adam::new(agent.named_vars(), ppo.learning_rate.0, ppo.adam_eps.0)?;
        Ok(agent)
    }

    /// A copy with its own parameters (and fresh optimizer state), frozen
    /// against this agent's later updates: guidance's view of the best agent.
    pub fn snapshot(&self, ppo: &PpoConfig) -> Result<Agent> {
        let copy = Agent::new(
            self.dims.clone(),
            ppo,
            &mut crate::train::nn::rng_for(0, &[]),
        )?;
        for ((_, to), (_, from)) in copy.named_vars().iter().zip(self.named_vars()) {
            to.set(&from.as_tensor().copy()?)?;
        }
        Ok(copy)
    }

    /// Every parameter by name (the checkpoint layout), in optimizer order.
    pub fn named_vars(&self) -> Vec<(String, Var)> {
        let mut out = Vec::new();
        if let Some(t) = &self.trunk {
            t.named("trunk", &mut out);
        }
        self.policy.named("policy", &mut out);
        if let Some(s) = &self.log_std {
            out.push(("policy.log_std".into(), s.clone()));
        }
        self.value.named("value", &mut out);
        self.bd_est.named("bd_estimator", &mut out);
        out
    }

    /// Acts in `n` states (`obs` row-major): the env actions and, per state,
    /// the stored action values and their log-probability.
    pub fn act(
        &self,
        obs: &[f32],
        n: usize,
        rng: &mut ChaCha8Rng,
        greedy: bool,
    ) -> Result<Sampled> {
        let h = self.features(&tensor(obs.to_vec(), n, self.dims.obs)?)?;
        let out = self.policy.forward(&h, None)?.to_vec2::<f32>()?;
        self.sample(out, rng, greedy)
    }

    /// [`Agent::act`] while collecting a rollout (never greedy), and, where
    /// the agent shares a CNN trunk, its value and V_B heads on the same
    /// features: the update reads them ([`Rollout::at_act`]) instead of
    /// passing the whole rollout through the trunk again (about 5 % of a
    /// Boxing round). Without a trunk the heads are each a whole network,
    /// so nothing is saved and nothing is returned.
    pub fn act_in_rollout(
        &self,
        obs: &[f32],
        feats: &[f32],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Sampled, Option<ActValues>)> {
        let h = self.features(&tensor(obs.to_vec(), n, self.dims.obs)?)?;
        let out = self.policy.forward(&h, None)?;
        let at_act = match self.trunk {
            Some(_) => Some(ActValues {
                values: to_f64(&self.value.forward(&h, None)?)?,
                bd: to_f64(
                    &self
                        .bd_est
                        .forward(&h, self.feats_tensor(feats, n)?.as_ref())?,
                )?,
                outputs: out.flatten_all()?.to_vec1::<f32>()?,
            }),
            None => None,
        };
        Ok((self.sample(out.to_vec2::<f32>()?, rng, false)?, at_act))
    }

    /// Draws (or, greedy, picks) an action from each row of the policy's
    /// raw outputs.
    fn sample(&self, out: Vec<Vec<f32>>, rng: &mut ChaCha8Rng, greedy: bool) -> Result<Sampled> {
        let n = out.len();
        let mut actions = Vec::with_capacity(n);
        let mut stored = Vec::new();
        let mut logps = Vec::with_capacity(n);
        match &self.dims.space {
            ActSpace::Discrete(_) => {
                for logits in out {
                    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let w: Vec<f64> = logits.iter().map(|&l| ((l - max) as f64).exp()).collect();
                    let z: f64 = w.iter().sum();
                    let a = if greedy {
                        (0..w.len())
                            .max_by(|&i, &j| w[i].total_cmp(&w[j]).then(j.cmp(&i)))
                            .unwrap_or(0)
                    } else {
                        let u = crate::seeded::unit_f64(rng) * z;
                        let mut acc = 0.0;
                        let mut pick = w.len() - 1;
                        for (i, x) in w.iter().enumerate() {
                            acc += x;
                            if u < acc {
                                pick = i;
                                break;
                            }
                        }
                        pick
                    };
                    logps.push(((w[a] / z).ln()) as f32);
                    stored.push(a as f32);
                    actions.push(crate::env::Action::Discrete(a));
                }
            }
            ActSpace::Continuous { low, high } => {
                let log_std = match &self.log_std {
                    Some(s) => s.as_tensor().to_vec1::<f32>()?,
                    None => vec![0.0; low.len()],
                };
                for mean in out {
                    let mut lp = 0.0;
                    let mut env_a = Vec::with_capacity(mean.len());
                    for (k, &mu) in mean.iter().enumerate() {
                        let ls = log_std[k] as f64;
                        let z = if greedy { 0.0 } else { normal(rng) };
                        let a = mu as f64 + ls.exp() * z;
                        lp += -0.5 * z * z - ls - 0.5 * LN_2PI;
                        stored.push(a as f32);
                        env_a.push(a.clamp(low[k], high[k]));
                    }
                    logps.push(lp as f32);
                    actions.push(crate::env::Action::Continuous(env_a));
                }
            }
        }
        Ok((actions, stored, logps))
    }

    /// What the heads see: the shared CNN's features, or the observation
    /// itself (each net then applies its own trunk).
    fn features(&self, obs: &Tensor) -> Result<Tensor> {
        match &self.trunk {
            Some(cnn) => cnn.forward(obs),
            None => Ok(obs.clone()),
        }
    }

    /// V(s) for `n` states.
    pub fn values(&self, obs: &[f32], n: usize) -> Result<Vec<f64>> {
        let h = self.features(&tensor(obs.to_vec(), n, self.dims.obs)?)?;
        to_f64(&self.value.forward(&h, None)?)
    }

    /// V(s) and V_B(s, feats) (`n × L`, row-major) for `n` states, from one
    /// pass of the trunk.
    fn values_and_bd(&self, obs: &[f32], feats: &[f32], n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
        let h = self.features(&tensor(obs.to_vec(), n, self.dims.obs)?)?;
        let v = to_f64(&self.value.forward(&h, None)?)?;
        let f = self.feats_tensor(feats, n)?;
        let b = to_f64(&self.bd_est.forward(&h, f.as_ref())?)?;
        Ok((v, b))
    }

    /// The encoder features as a tensor, `None` when the spec has none.
    fn feats_tensor(&self, feats: &[f32], n: usize) -> Result<Option<Tensor>> {
        if self.dims.feats == 0 {
            return Ok(None);
        }
        tensor(feats.to_vec(), n, self.dims.feats).map(Some)
    }

    /// Per state: the policy's raw outputs (logits or means), `n` rows.
    pub fn policy_outputs(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        let h = self.features(&tensor(obs.to_vec(), n, self.dims.obs)?)?;
        self.policy
            .forward(&h, None)?
            .flatten_all()?
            .to_vec1::<f32>()
    }

    /// DvD's embedding of the policy on `obs` (a tensor of observations):
    /// the action probabilities (discrete) or the Gaussian means, `[n, w]`,
    /// with gradients. σ is state-independent here, so it is left out.
    fn embedding(&self, obs: &Tensor) -> Result<Tensor> {
        let out = self.policy.forward(&self.features(obs)?, None)?;
        match self.dims.space {
            ActSpace::Discrete(_) => candle_nn::ops::softmax(&out, D::Minus1),
            ActSpace::Continuous { .. } => Ok(out),
        }
    }

    /// `Agent::embedding` on `n` states, detached, flattened.
    pub fn embed(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        self.embedding(&tensor(obs.to_vec(), n, self.dims.obs)?)?
            .flatten_all()?
            .to_vec1::<f32>()
    }

    /// DvD's surrogate `−factor · <g, e(θ)>` on its probe states
    /// (`probes`, the push's states as a tensor), g = ∂ log det K / ∂e at
    /// the current embedding e; its gradient is −factor · ∂ log det K / ∂θ.
    fn dvd_loss(&self, probes: &Tensor, push: &EmbeddingPush) -> Result<Tensor> {
        let e = self.embedding(probes)?;
        let own = to_f64(&e.flatten_all()?)?;
        let g: Vec<f32> = push.grad_at(&own)?.into_iter().map(|x| x as f32).collect();
        let g = Tensor::from_vec(g, e.shape(), &cpu())?;
        (e * g)?.sum_all()? * (-push.factor)
    }

    /// Width of a policy output row: the number of actions (logits) or the
    /// action dimension (means).
    pub fn policy_width(&self) -> usize {
        match self.dims.space {
            ActSpace::Discrete(k) => k,
            ActSpace::Continuous { .. } => self.dims.space.width(),
        }
    }

    /// The imitation loss of the policy outputs `out` toward a guide's
    /// `target` outputs: the cross-entropy to the guide's action
    /// distribution (discrete; its KL up to a constant), or the mean squared
    /// difference of the Gaussian means (continuous; the public code's MSE).
    fn guidance_loss(&self, out: &Tensor, target: &Tensor) -> Result<Tensor> {
        Ok(match self.dims.space {
            ActSpace::Discrete(_) => {
                let p = candle_nn::ops::softmax(target, D::Minus1)?;
                let logp = candle_nn::ops::log_softmax(out, D::Minus1)?;
                (p * logp)?.sum(1)?.mean_all()?.neg()?
            }
            ActSpace::Continuous { .. } => (out - target)?.sqr()?.mean_all()?,
        })
    }

    /// (log π(a|s), entropy, raw policy outputs) for a mini-batch, from
    /// what the heads see (`features`).
    fn logp_entropy(&self, h: &Tensor, actions: &Tensor) -> Result<(Tensor, Tensor, Tensor)> {
        let out = self.policy.forward(h, None)?;
        match (&self.dims.space, &self.log_std) {
            (ActSpace::Continuous { .. }, Some(log_std)) => {
                let ls = log_std.as_tensor();
                let std = ls.exp()?;
                let z = actions.broadcast_sub(&out)?.broadcast_div(&std)?;
                let lp = ((z.sqr()? * -0.5)?.broadcast_sub(ls)? - 0.5 * LN_2PI)?.sum(1)?;
                let ent = ((ls + (0.5 + 0.5 * LN_2PI))?.sum_all()?).clone();
                Ok((lp, ent, out))
            }
            _ => {
                let logp_all = candle_nn::ops::log_softmax(&out, D::Minus1)?;
                let idx = actions.to_dtype(DType::U32)?;
                let lp = logp_all.gather(&idx, 1)?.squeeze(1)?;
                let ent = (logp_all.exp()? * &logp_all)?.sum(1)?.mean_all()?.neg()?;
                Ok((lp, ent, out))
            }
        }
    }

    /// Advantages for the rollout: (A_R, returns, D, BD targets), all
    /// time-major; D = Σ_i g_i Â_{B_i} (zero when `push` is `None`).
    #[allow(clippy::type_complexity)]
    pub fn advantages(
        &self,
        ro: &Rollout,
        params: &PpoParams,
        push: Option<&DiversitySignal>,
        exact: Option<&mut ExactPush>,
    ) -> Result<Targets> {
        let ppo = &params.ppo;
        let (e, t, l) = (ro.envs, ro.steps, self.dims.bds);
        let n = e * t;
        let (values, bdv) = match ro.act_values(l, self.policy_width())? {
            Some(a) => (a.values.clone(), a.bd.clone()),
            None => self.values_and_bd(&ro.obs, &ro.feats, n)?,
        };
        let (last_v, last_bdv) = self.values_and_bd(&ro.last_obs, &ro.last_feats, e)?;
        let mut adv = vec![0.0; n];
        let mut ret = vec![0.0; n];
        let mut div = vec![0.0; n];
        let mut bd_target = vec![0.0f32; n * l];
        // V_B's advantage carries the push unless the exact one alone does
        // (under `split`, for the BDs the action does not move directly).
        let estimator_weights = push
            .filter(|_| ppo.action_gradient.uses_estimator())
            .map(|p| {
                let discrete = matches!(self.dims.space, ActSpace::Discrete(_));
                let s = match ro.effect() {
                    Some(Effect::PerSample(x)) => spread(x, l, self.policy_width(), discrete),
                    Some(Effect::Episode(s)) => s.to_vec(),
                    None => vec![],
                };
                ppo.action_gradient.estimator_weights(&p.grad, &s, discrete)
            });
        let ends: Vec<Vec<bool>> = (0..e)
            .map(|k| (0..t).map(|s| ro.ends[s * e + k]).collect())
            .collect();
        for k in 0..e {
            let r: Vec<f64> = (0..t).map(|s| ro.rewards[s * e + k]).collect();
            let v: Vec<f64> = (0..t).map(|s| values[s * e + k]).collect();
            let (a, g) = gae(&r, &v, &ends[k], last_v[k], ppo.gamma.0, ppo.gae_lambda.0);
            for s in 0..t {
                adv[s * e + k] = a[s];
                ret[s * e + k] = g[s];
            }
            for i in 0..l {
                // The BD as a "reward" (γ = 1): terminal, or dense as it
                // accrues; bootstrapped by V_B at the cut.
                let rb: Vec<f64> = (0..t)
                    .map(|s| bd_reward(ro, params, s * e + k, i))
                    .collect();
                let vb: Vec<f64> = (0..t).map(|s| bdv[(s * e + k) * l + i]).collect();
                let last = last_bdv[k * l + i];
                let (ab, _) = gae(&rb, &vb, &ends[k], last, 1.0, params.bd.gae_lambda.0);
                // Targets: λ = 1, i.e. the episode's final BD (dense: what is
                // still to come of it) where it ended in this rollout (eq. 4),
                // V_B at the cut otherwise.
                let (_, target) = gae(&rb, &vb, &ends[k], last, 1.0, 1.0);
                for s in 0..t {
                    let at = s * e + k;
                    bd_target[at * l + i] = target[s] as f32;
                    if let Some(w) = &estimator_weights {
                        div[at] += w[i] * ab[s];
                    }
                }
            }
        }
        if params.normalize_diversity && push.is_some() {
            // Each part of the push by its own spread: V_B's D is mostly
            // its estimation noise, which weighing the two together by
            // their raw spreads would let drown the exact part
            // (docs/protocol-results.md, the tunnel's tuning).
            if let Some(x) = exact {
                x.normalize();
            }
            let sd = population_sd(&div);
            for d in &mut div {
                *d /= sd + 1e-8;
            }
        }
        if let Some(p) = push {
            for d in &mut div {
                *d *= p.lambda;
            }
        }
        let diag = PushDiagnostics {
            bd_r2: PushDiagnostics::r2(&bdv, &bd_target, &ends_inside(&ro.ends, e, t), l),
            div_share: push.and_then(|_| PushDiagnostics::share(&adv, &div)),
        };
        Ok(Targets {
            adv,
            ret,
            div,
            bd: bd_target,
            diag,
        })
    }

    /// The PPO update over the rollout: `update_epochs` passes over it in
    /// shuffled mini-batches, one Adam step each; returns the mean losses.
    pub fn update(
        &mut self,
        ro: &Rollout,
        params: &PpoParams,
        push: Option<&DiversitySignal>,
        guide: Option<&GuideTargets>,
        dvd: Option<&EmbeddingPush>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Losses> {
        let ppo = &params.ppo;
        let n = ro.envs * ro.steps;
        let mut exact = match (push, ro.effect()) {
            (Some(p), Some(effect)) if params.ppo.action_gradient.uses_exact() => ExactPush::new(
                &self.dims.space,
                effect,
                p,
                &match ro.act_values(self.dims.bds, self.policy_width())? {
                    Some(a) => a.outputs.clone(),
                    None => self.policy_outputs(&ro.obs, n)?,
                },
                &ro.actions,
            )?,
            _ => None,
        };
        let targets = self.advantages(ro, params, push, exact.as_mut())?;
        let mb = ppo.minibatch_size.0.min(n);
        let mut idx: Vec<usize> = (0..n).collect();
        let mut sums = Losses::zeros(&LOSS_NAMES);
        let mut count = 0.0;
        // DvD's probe states, once for every mini-batch.
        let probes = match dvd {
            Some(d) => Some((tensor(d.probes.to_vec(), d.n, self.dims.obs)?, d)),
            None => None,
        };
        for _ in 0..ppo.update_epochs.0 {
            // Fisher–Yates with the agent's seeded stream.
            for i in (1..n).rev() {
                let j = (rng.next_u64() % (i as u64 + 1)) as usize;
                idx.swap(i, j);
            }
            for chunk in idx.chunks(mb) {
                let batch = self.minibatch(ro, &targets, chunk, ppo.normalize_advantages, guide)?;
                let (loss, parts) =
                    self.minibatch_loss(&batch, params, guide, probes.as_ref(), exact.as_ref())?;
                self.opt.step(&loss, ppo.max_grad_norm.0)?;
                for (name, v) in parts.values()? {
                    sums.add(name, v);
                }
                count += 1.0;
            }
        }
        let mut losses = sums.divided(count);
        targets.diag.add_to(&mut losses);
        if let Some(x) = &exact {
            losses.add("exact_sd", x.sd);
        }
        Ok(losses)
    }

    /// The rollout's rows at `chunk` as tensors, with the advantage each
    /// sample's policy term uses: A_R (normalized per mini-batch when asked)
    /// plus the diversity advantage.
    fn minibatch(
        &self,
        ro: &Rollout,
        t: &Targets,
        chunk: &[usize],
        normalize: bool,
        guide: Option<&GuideTargets>,
    ) -> Result<MiniBatch> {
        let (od, fd, l) = (self.dims.obs, self.dims.feats, self.dims.bds);
        let w = match self.dims.space {
            ActSpace::Discrete(_) => 1,
            ActSpace::Continuous { .. } => self.dims.space.width(),
        };
        let b = chunk.len();
        let gather = |src: &[f32], width: usize| -> Vec<f32> {
            chunk
                .iter()
                .flat_map(|&i| src[i * width..(i + 1) * width].iter().copied())
                .collect()
        };
        let mut a_r: Vec<f64> = chunk.iter().map(|&i| t.adv[i]).collect();
        if normalize && b > 1 {
            let mean = a_r.iter().sum::<f64>() / b as f64;
            let sd = (a_r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (b - 1) as f64).sqrt();
            for x in &mut a_r {
                *x = (*x - mean) / (sd + 1e-8);
            }
        }
        let a: Vec<f32> = chunk
            .iter()
            .zip(&a_r)
            .map(|(&i, x)| (x + t.div[i]) as f32)
            .collect();
        let rets: Vec<f32> = chunk.iter().map(|&i| t.ret[i] as f32).collect();
        let pw = self.policy_width();
        Ok(MiniBatch {
            obs: tensor(gather(&ro.obs, od), b, od)?,
            actions: tensor(gather(&ro.actions, w), b, w)?,
            old_logp: Tensor::from_vec(gather(&ro.logp, 1), b, &cpu())?,
            advantages: Tensor::from_vec(a, b, &cpu())?,
            returns: Tensor::from_vec(rets, b, &cpu())?,
            feats: match fd {
                0 => None,
                _ => Some(tensor(gather(&ro.feats, fd), b, fd)?),
            },
            bd_targets: tensor(gather(&t.bd, l), b, l)?,
            rows: chunk.to_vec(),
            guide_targets: match guide {
                Some(g) => Some(tensor(gather(&g.targets, pw), b, pw)?),
                None => None,
            },
        })
    }

    /// One mini-batch's loss: the clipped policy term, c1 · the value MSE,
    /// the BD estimator's MSE, −entropy, and the imitation, DvD and exact
    /// push ([`ExactPush`]) terms when the round has them.
    fn minibatch_loss(
        &self,
        mb: &MiniBatch,
        params: &PpoParams,
        guide: Option<&GuideTargets>,
        probes: Option<&(Tensor, &EmbeddingPush)>,
        exact: Option<&ExactPush>,
    ) -> Result<(Tensor, LossParts)> {
        let ppo = &params.ppo;
        let h = self.features(&mb.obs)?;
        let (lp, ent, out) = self.logp_entropy(&h, &mb.actions)?;
        let log_ratio = (&lp - &mb.old_logp)?;
        let ratio = log_ratio.exp()?;
        let clip = ppo.clip.0;
        let s1 = (&ratio * &mb.advantages)?;
        let s2 = (ratio.clamp(1.0 - clip, 1.0 + clip)? * &mb.advantages)?;
        let pg = s1.minimum(&s2)?.mean_all()?.neg()?;
        let v = self.value.forward(&h, None)?.squeeze(1)?;
        let vloss = (v - &mb.returns)?.sqr()?.mean_all()?;
        let bdloss = (self.bd_est.forward(&h, mb.feats.as_ref())? - &mb.bd_targets)?
            .sqr()?
            .mean_all()?;
        let mut loss = (((&pg + (&vloss * ppo.value_coef.0)?)? + (&bdloss * params.bd.coef.0)?)?
            - (&ent * self.entropy_coef)?)?;
        let mut guidance = None;
        if let (Some(g), Some(target)) = (guide, &mb.guide_targets) {
            let gl = self.guidance_loss(&out, target)?;
            guidance = Some(gl.to_scalar::<f32>()? as f64);
            loss = (loss + (gl * g.coef)?)?;
        }
        if let Some((t, d)) = probes {
            loss = (loss + self.dvd_loss(t, d)?)?;
        }
        if let Some(x) = exact {
            loss = (loss + x.loss(&self.dims.space, &out, &mb.rows)?)?;
        }
        let kl = ((ratio - 1.0)? - log_ratio)?.mean_all()?;
        Ok((
            loss,
            LossParts {
                policy: pg,
                value: vloss,
                bd: bdloss,
                entropy: ent,
                approx_kl: kl,
                guidance,
            },
        ))
    }

    /// The BD estimator's MSE toward `targets` on (obs, feats), and one step
    /// on it; for tests and diagnostics.
    pub fn fit_bd_step(
        &mut self,
        obs: &[f32],
        feats: &[f32],
        targets: &[f32],
        n: usize,
    ) -> Result<f64> {
        let t = tensor(targets.to_vec(), n, self.dims.bds)?;
        let h = self.features(&tensor(obs.to_vec(), n, self.dims.obs)?)?;
        let f = self.feats_tensor(feats, n)?;
        let loss = (self.bd_est.forward(&h, f.as_ref())? - t)?
            .sqr()?
            .mean_all()?;
        let v = loss.to_scalar::<f32>()? as f64;
        self.opt.step(&loss, 0.0)?;
        Ok(v)
    }
}

impl Actor for Agent {
    fn act(
        &self,
        obs: &[f32],
        n: usize,
        rng: &mut ChaCha8Rng,
        greedy: bool,
    ) -> Result<Vec<crate::env::Action>> {
        Ok(Agent::act(self, obs, n, rng, greedy)?.0)
    }

    fn guide_targets(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        self.policy_outputs(obs, n)
    }
}

#[cfg(test)]
#[path = "agent_tests.rs"]
mod tests;
