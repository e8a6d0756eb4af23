//! The TD3 update (Fujimoto et al. 2018) with the state-action BD
//! estimator Q_B and the diversity term of eq. 8.
//!
//! * **Q_R**: twin critics toward `y = r + γ·(1 − terminated)·min(Q1', Q2')(s', a')`,
//!   `a' = clamp(π'(s') + clamp(σ·ε, −c, c)·scale, low, high)` (target policy
//!   smoothing; the noise is scaled to the action range as CleanRL does). A
//!   time-limit cut (`truncated`) bootstraps: only `terminated` stops it.
//! * **Q_B** (eq. 5, γ = 1): toward the episode's final BD at the step that
//!   ends it (terminated *or* truncated: the BD is defined on the episode
//!   either way), elsewhere `Q_B'(s', f', a')` with the same smoothed target
//!   action `a'` as Q_R's target (the smoothing regularizes both estimates
//!   the same way).
//! * **Actor**, every `policy_delay` critic steps, then Polyak targets:
//!   `L = −c_R·Q_R(s, π(s)) − λ_j·c_D·Σ_i (∂f/∂B̂_{j,i})·Q_{B,i}(s, π(s))`
//!   (eq. 8), averaged over the batch, plus the guidance MSE when guided.
//!
//! **Scaling of the two terms** (`normalize`, the analogue of PPO's
//! `lambda.normalize_diversity`): the actor only ever sees a critic through
//! its action gradient, `g = ∂Q/∂a`, so each term is divided by the batch
//! RMS of its own action gradient, `c = 1 / sqrt(mean_b ‖g_b‖²)`, detached.
//! Both pushes on the action then have unit RMS and λ_j is the ratio of the
//! diversity push to the quality push, independent of the reward's and the
//! BDs' units, of the size of ∂f/∂B̂ and of any constant offset of Q (which
//! a scale from |Q| itself, as in TD3+BC, would not be). A term whose
//! gradient is exactly 0 (no push) contributes nothing. With `normalize`
//! off, `c_R = c_D = 1`: eq. 8 as written.
//!
//! The actor's gradient is computed in two stages that give exactly the
//! gradient of `L`: the critics are differentiated with respect to the
//! action alone (weights detached, [`forward_frozen`]), and the detached,
//! scaled pushes `p_b` enter the surrogate `−(1/B)·Σ_b p_b · π(s_b)`,
//! whose gradient in the actor's parameters is that of `L` by the chain
//! rule (tested against central finite differences).

use super::nets::{forward_frozen, q, q_bd, Td3Nets, NETS};
use super::optim::NamedAdam;
use super::replay::Batch;
use crate::train::nn::{normal, Result};
use candle_core::{DType, Device, Tensor, Var};
use rand::rngs::ChaCha8Rng;

/// The update's hyperparameters (Table 9's defaults in `Td3Config`).
#[derive(Debug, Clone, PartialEq)]
pub struct Hyper {
    pub gamma: f64,
    pub tau: f64,
    pub policy_noise: f64,
    pub noise_clip: f64,
    pub policy_delay: usize,
    /// Scale each actor term by its action-gradient RMS (module docs).
    pub normalize: bool,
    /// Train Q_B. Only a method that pushes with it (`qsd-pbt`) needs it;
    /// for the others it would be ~a third of every update for nothing, so
    /// it keeps its initial weights (its target too).
    pub train_q_bd: bool,
}

/// Agent j's diversity signal for a round: its row of ∂f/∂B̂ and λ_j.
#[derive(Debug, Clone, Copy)]
pub struct Signal<'a> {
    pub weights: &'a [f64],
    pub lambda: f64,
}

impl Signal<'_> {
    /// True when the diversity term cannot move the actor.
    pub fn is_off(&self) -> bool {
        self.lambda == 0.0 || self.weights.iter().all(|&w| w == 0.0)
    }
}

/// Guidance: an MSE pull of the actor's actions toward a teacher's
/// actions on the same batch of states (`[B, A]`).
pub struct Guide {
    pub targets: Tensor,
    pub coef: f64,
}

/// What one update measured.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Losses {
    pub critic: f64,
    /// Q_B's loss, when it trains.
    pub q_bd: Option<f64>,
    /// The actor's loss, on the steps that updated it.
    pub actor: Option<f64>,
}

/// The actor's loss and the scales it used.
pub struct ActorLoss {
    /// The surrogate to differentiate (its value is `L`).
    pub loss: Tensor,
    pub value: f64,
    /// (c_R, c_D).
    pub scales: (f64, f64),
}

pub struct Learner {
    pub nets: Td3Nets,
    /// critic1, critic2 and q_bd (their losses are independent, so one
    /// Adam over the three is three Adams).
    pub critic_opt: NamedAdam,
    pub actor_opt: NamedAdam,
    pub hyper: Hyper,
    /// Critic steps taken.
    pub updates: u64,
    /// DvD's term for the current round (`method: dvd`), set by the
    /// backbone before each step's updates.
    pub dvd: Option<DvdTerm>,
}

/// The embedding push, owned for one step's updates: the probe
/// observations `[P, obs]`, the objective, this agent's row and the factor
/// ([`crate::train::backbone::EmbeddingPush`]). The actor loss adds
/// `−factor · <g, μ(probes)>` with g = ∂J / ∂e at the actor's current
/// actions (DvD: J = log det K).
pub struct DvdTerm {
    pub probes: Tensor,
    pub objective: std::sync::Arc<dyn crate::train::backbone::EmbeddingObjective>,
    pub agent: usize,
    pub factor: f64,
}

impl DvdTerm {
    pub fn new(
        p: &crate::train::backbone::EmbeddingPush,
        obs: usize,
        dtype: DType,
    ) -> Result<DvdTerm> {
        let probes = Tensor::from_vec(p.probes.to_vec(), (p.n, obs), &Device::Cpu)?;
        Ok(DvdTerm {
            probes: probes.to_dtype(dtype)?,
            objective: p.objective.clone(),
            agent: p.agent,
            factor: p.factor,
        })
    }

    /// `−factor · <g, e>` for the actor's actions `e` on the probes.
    fn loss(&self, e: &Tensor) -> Result<Tensor> {
        let own: Vec<f64> = e.to_dtype(DType::F64)?.flatten_all()?.to_vec1()?;
        let g = self.objective.grad_at(self.agent, &own)?;
        let g = Tensor::from_vec(g, e.shape(), &Device::Cpu)?.to_dtype(e.dtype())?;
        (e * g)?.sum_all()? * (-self.factor)
    }
}

impl Learner {
    pub fn new(nets: Td3Nets, hyper: Hyper, lr: f64, adam_eps: f64) -> Result<Learner> {
        let critic_opt = NamedAdam::new(
            nets.params_of(&["critic1", "critic2", "q_bd"]),
            lr,
            adam_eps,
        )?;
        let actor_opt = NamedAdam::new(nets.params_of(&["actor"]), lr, adam_eps)?;
        Ok(Learner {
            nets,
            critic_opt,
            actor_opt,
            hyper,
            updates: 0,
            dvd: None,
        })
    }

    /// The smoothed target action `a'` for standard-normal draws `eps` `[B, A]`.
    pub fn target_action(&self, next_obs: &Tensor, eps: &Tensor) -> Result<Tensor> {
        let h = &self.hyper;
        let noise = (eps * h.policy_noise)?
            .clamp(-h.noise_clip, h.noise_clip)?
            .broadcast_mul(&self.nets.scale)?;
        self.nets.clamp(&(self.nets.target_act(next_obs)? + noise)?)
    }

    /// (y_R `[B, 1]`, y_B `[B, L]` when Q_B trains), detached.
    pub fn targets(&self, b: &Batch, eps: &Tensor) -> Result<(Tensor, Option<Tensor>)> {
        let n = &self.nets;
        let a_next = self.target_action(&b.next_obs, eps)?;
        let q1 = q(&n.target_critic1, &b.next_obs, &a_next)?;
        let q2 = q(&n.target_critic2, &b.next_obs, &a_next)?;
        let y_r = reward_target(
            &b.reward,
            &b.terminated,
            self.hyper.gamma,
            &q1.minimum(&q2)?,
        )?;
        if !self.hyper.train_q_bd {
            return Ok((y_r.detach(), None));
        }
        let qb_next = q_bd(&n.target_q_bd, &b.next_obs, &b.next_feats, &a_next)?;
        let y_b = bd_target(&b.ended, &b.final_bd, &qb_next)?;
        Ok((y_r.detach(), Some(y_b.detach())))
    }

    /// One step of the critics and (when it trains) Q_B; returns (Q_R loss,
    /// Q_B loss).
    pub fn critic_step(&mut self, b: &Batch, eps: &Tensor) -> Result<(f64, Option<f64>)> {
        let (y_r, y_b) = self.targets(b, eps)?;
        let n = &self.nets;
        let l1 = mse(&q(&n.critic1, &b.obs, &b.action)?, &y_r)?;
        let l2 = mse(&q(&n.critic2, &b.obs, &b.action)?, &y_r)?;
        let mut loss = (l1 + l2)?;
        let critic = scalar(&loss)?;
        let mut q_bd_loss = None;
        if let Some(y_b) = y_b {
            let lb = mse(&q_bd(&n.q_bd, &b.obs, &b.feats, &b.action)?, &y_b)?;
            q_bd_loss = Some(scalar(&lb)?);
            loss = (loss + lb)?;
        }
        self.critic_opt.step(&loss)?;
        Ok((critic, q_bd_loss))
    }

    /// The actor's loss on `obs` / `feats` (module docs).
    pub fn actor_loss(
        &self,
        obs: &Tensor,
        feats: &Tensor,
        signal: Signal,
        guide: Option<&Guide>,
    ) -> Result<ActorLoss> {
        let n = &self.nets;
        let a = n.act(obs)?;
        let a_in = Var::from_tensor(&a.detach())?;
        let batch = obs.dim(0)? as f64;
        let q_r = forward_frozen(&n.critic1, &Tensor::cat(&[obs, a_in.as_tensor()], 1)?)?;
        let g_r = action_grad(&q_r, &a_in)?;
        let c_r = self.scale_of(&g_r, batch)?;
        let mut push = (&g_r * c_r)?;
        let mut value = -scalar(&q_r.mean_all()?)? * c_r;
        let mut c_d = 0.0;
        if !signal.is_off() {
            let w = Tensor::from_vec(
                signal.weights.to_vec(),
                (signal.weights.len(), 1),
                &Device::Cpu,
            )?
            .to_dtype(n.dtype)?;
            let qb = forward_frozen(&n.q_bd, &Tensor::cat(&[obs, feats, a_in.as_tensor()], 1)?)?;
            let d = qb.matmul(&w)?;
            let g_d = action_grad(&d, &a_in)?;
            c_d = self.scale_of(&g_d, batch)?;
            push = (push + (g_d * (signal.lambda * c_d))?)?;
            value -= signal.lambda * c_d * scalar(&d.mean_all()?)?;
        }
        let mut loss = ((push.detach() * &a)?.sum_all()? * (-1.0 / batch))?;
        if let Some(d) = &self.dvd {
            loss = (loss + d.loss(&n.act(&d.probes)?)?)?;
        }
        if let Some(g) = guide {
            let pull = mse(&a, &g.targets.to_dtype(n.dtype)?.detach())?;
            value += g.coef * scalar(&pull)?;
            loss = (loss + (pull * g.coef)?)?;
        }
        Ok(ActorLoss {
            loss,
            value,
            scales: (c_r, c_d),
        })
    }

    /// `1 / RMS` of per-sample action gradients `g` `[B, A]` when
    /// normalizing (0 for an all-zero gradient), else 1.
    fn scale_of(&self, g: &Tensor, batch: f64) -> Result<f64> {
        if !self.hyper.normalize {
            return Ok(1.0);
        }
        let rms = (scalar(&g.sqr()?.sum_all()?)? / batch).sqrt();
        Ok(if rms > 0.0 { 1.0 / rms } else { 0.0 })
    }

    /// One TD3 update on `b`: critics and Q_B, then (every `policy_delay`
    /// steps) the actor and the targets. `rng` draws the smoothing noise.
    pub fn update(
        &mut self,
        b: &Batch,
        rng: &mut ChaCha8Rng,
        signal: Signal,
        guide: Option<&Guide>,
    ) -> Result<Losses> {
        let eps = standard_normal(b.action.dims(), self.nets.dtype, rng)?;
        let (critic, q_bd) = self.critic_step(b, &eps)?;
        self.updates += 1;
        let mut actor = None;
        if self.updates.is_multiple_of(self.hyper.policy_delay as u64) {
            let l = self.actor_loss(&b.obs, &b.feats, signal, guide)?;
            self.actor_opt.step(&l.loss)?;
            actor = Some(l.value);
            let trained: Vec<&str> = NETS
                .into_iter()
                .filter(|&n| n != "q_bd" || self.hyper.train_q_bd)
                .collect();
            self.nets.update_targets(self.hyper.tau, &trained)?;
        }
        Ok(Losses {
            critic,
            q_bd,
            actor,
        })
    }
}

/// `r + γ·(1 − terminated)·q_next`; exactly `r` where terminated.
pub fn reward_target(
    reward: &Tensor,
    terminated: &Tensor,
    gamma: f64,
    q_next: &Tensor,
) -> Result<Tensor> {
    let live = terminated.affine(-1.0, 1.0)?;
    reward + (live * q_next)?.affine(gamma, 0.0)?
}

/// Q_B's target: exactly the final BD where the episode ended, `qb_next`
/// elsewhere (γ = 1, no reward: the BD is the episode's only "reward").
pub fn bd_target(ended: &Tensor, final_bd: &Tensor, qb_next: &Tensor) -> Result<Tensor> {
    let mask = ended.ge(0.5)?.broadcast_as(qb_next.shape())?.contiguous()?;
    mask.where_cond(&final_bd.to_dtype(qb_next.dtype())?, qb_next)
}

/// Per-sample `∂y_b/∂a_b` of `y` `[B, k]` (summed over k) at the input `a`.
fn action_grad(y: &Tensor, a: &Var) -> Result<Tensor> {
    let grads = y.sum_all()?.backward()?;
    match grads.get(a) {
        Some(g) => Ok(g.detach()),
        None => a.as_tensor().zeros_like(),
    }
}

/// Standard-normal draws from the seeded stream.
pub fn standard_normal(dims: &[usize], dtype: DType, rng: &mut ChaCha8Rng) -> Result<Tensor> {
    let n = dims.iter().product();
    let data: Vec<f64> = (0..n).map(|_| normal(rng)).collect();
    Tensor::from_vec(data, dims, &Device::Cpu)?.to_dtype(dtype)
}

fn mse(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    (a - b)?.sqr()?.mean_all()
}

fn scalar(t: &Tensor) -> Result<f64> {
    t.to_dtype(DType::F64)?.to_scalar::<f64>()
}
