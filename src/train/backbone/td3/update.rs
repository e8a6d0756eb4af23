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
//!   (eq. 8), averaged over the batch, plus the round's other [`Terms`]:
//!   guidance's MSE toward the best agent's actions on the same states, and
//!   DvD's push on the probe states.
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

use super::config::ActionGradient;
use super::nets::{forward_frozen, q, q_bd, Td3Nets, NETS};
use crate::train::backbone::{EmbeddingPush, Guide, Losses};
use crate::train::nn::{normal, Adam, Result};
use crate::train::replay::Batch;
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
    /// Where the diversity push on the action comes from.
    pub action_gradient: ActionGradient,
}

/// What a round adds to the actor's loss, in TD3's terms. `Td3::terms` is
/// the one place that reads them off the population's `Round`.
#[derive(Default)]
pub struct Terms<'a> {
    /// Eq. 8's push (`None`: train for quality only).
    pub diversity: Option<Diversity<'a>>,
    pub guide: Option<&'a Guide<'a>>,
    pub dvd: Option<Dvd<'a>>,
}

/// Agent j's diversity signal: its row of ∂f/∂B̂ (one weight per Q_B
/// output) and λ_j; with `td3.action_gradient` `exact` or `both`, the
/// exact direct push on the action `Σ_i w_i S_i` (one entry per action
/// component; `None` before the agent's first episode).
#[derive(Debug, Clone)]
pub struct Diversity<'a> {
    pub weights: &'a [f64],
    pub lambda: f64,
    pub exact: Option<Vec<f64>>,
    /// Q_B's weights where they differ from `weights` (`split`: 0 for the
    /// BDs the exact push carries; [`ActionGradient::estimator_weights`]).
    pub q_bd_weights: Option<Vec<f64>>,
}

impl Diversity<'_> {
    /// True when the term cannot move the actor: then it is left out, so a
    /// zero push trains bit-identically to none.
    pub fn is_off(&self) -> bool {
        self.lambda == 0.0 || self.weights.iter().all(|&w| w == 0.0)
    }
}

/// DvD's push with its probe states as a tensor `[P, obs]` in the
/// networks' dtype, built once per vector step.
pub struct Dvd<'a> {
    pub probes: Tensor,
    pub push: EmbeddingPush<'a>,
}

impl<'a> Dvd<'a> {
    pub fn new(push: EmbeddingPush<'a>, obs: usize, dtype: DType) -> Result<Dvd<'a>> {
        let probes = Tensor::from_vec(push.probes.to_vec(), (push.n, obs), &Device::Cpu)?;
        Ok(Dvd {
            probes: probes.to_dtype(dtype)?,
            push,
        })
    }

    /// `−factor · <g, e>` for the actor's actions `e` on the probes, g =
    /// ∂J / ∂e there (DvD: J = log det K, the other agents' embeddings as
    /// the round began).
    fn loss(&self, e: &Tensor) -> Result<Tensor> {
        let own: Vec<f64> = e.to_dtype(DType::F64)?.flatten_all()?.to_vec1()?;
        let g = self.push.grad_at(&own)?;
        let g = Tensor::from_vec(g, e.shape(), &Device::Cpu)?.to_dtype(e.dtype())?;
        (e * g)?.sum_all()? * (-self.push.factor)
    }
}

/// One agent's optimizers, each over parameters chosen by name: the
/// critics' (critic1, critic2 and q_bd: their losses are independent, so
/// one Adam over the three is three Adams) and the actor's. The critics'
/// step count is the number of updates taken.
pub struct Optimizers {
    pub critic: Adam,
    pub actor: Adam,
}

impl Optimizers {
    pub fn new(nets: &Td3Nets, lr: f64, eps: f64) -> Result<Optimizers> {
        Ok(Optimizers {
            critic: Adam::new(nets.params_of(&["critic1", "critic2", "q_bd"]), lr, eps)?,
            actor: Adam::new(nets.params_of(&["actor"]), lr, eps)?,
        })
    }
}

/// One TD3 update on the mini-batch `b`: the critics and (when it trains)
/// Q_B, then every `policy_delay` updates the actor and the targets; `rng`
/// draws the smoothing noise. The losses: `critic`, `q_bd` when it trains,
/// `actor` on the updates that stepped it.
pub fn update(
    nets: &Td3Nets,
    opt: &mut Optimizers,
    h: &Hyper,
    b: &Batch,
    rng: &mut ChaCha8Rng,
    terms: &Terms,
) -> Result<Losses> {
    let eps = standard_normal(b.action.dims(), nets.dtype, rng)?;
    let (y_r, y_b) = targets(nets, h, b, &eps)?;
    let l1 = mse(&q(&nets.critic1, &b.obs, &b.action)?, &y_r)?;
    let l2 = mse(&q(&nets.critic2, &b.obs, &b.action)?, &y_r)?;
    let mut loss = (l1 + l2)?;
    let mut losses = vec![("critic", scalar(&loss)?)];
    if let Some(y_b) = y_b {
        let lb = mse(&q_bd(&nets.q_bd, &b.obs, &b.feats, &b.action)?, &y_b)?;
        losses.push(("q_bd", scalar(&lb)?));
        loss = (loss + lb)?;
    }
    // TD3 clips no gradient.
    opt.critic.step(&loss, 0.0)?;
    if opt.critic.t.is_multiple_of(h.policy_delay as u64) {
        let l = actor_loss(nets, h, &b.obs, &b.feats, terms)?;
        opt.actor.step(&l.loss, 0.0)?;
        losses.push(("actor", l.value));
        if let Some(align) = l.q_bd_alignment {
            losses.push(("qb_align", align));
        }
        let trained: Vec<&str> = NETS
            .into_iter()
            .filter(|&n| n != "q_bd" || h.train_q_bd)
            .collect();
        nets.update_targets(h.tau, &trained)?;
    }
    Ok(Losses(losses))
}

/// The smoothed target action `a'` for standard-normal draws `eps` `[B, A]`.
pub fn target_action(nets: &Td3Nets, h: &Hyper, next_obs: &Tensor, eps: &Tensor) -> Result<Tensor> {
    let noise = (eps * h.policy_noise)?
        .clamp(-h.noise_clip, h.noise_clip)?
        .broadcast_mul(&nets.scale)?;
    nets.clamp(&(nets.target_act(next_obs)? + noise)?)
}

/// (y_R `[B, 1]`, y_B `[B, L]` when Q_B trains), detached.
pub fn targets(
    nets: &Td3Nets,
    h: &Hyper,
    b: &Batch,
    eps: &Tensor,
) -> Result<(Tensor, Option<Tensor>)> {
    let a_next = target_action(nets, h, &b.next_obs, eps)?;
    let q1 = q(&nets.target_critic1, &b.next_obs, &a_next)?;
    let q2 = q(&nets.target_critic2, &b.next_obs, &a_next)?;
    let y_r = reward_target(&b.reward, &b.terminated, h.gamma, &q1.minimum(&q2)?)?;
    if !h.train_q_bd {
        return Ok((y_r.detach(), None));
    }
    let qb_next = q_bd(&nets.target_q_bd, &b.next_obs, &b.next_feats, &a_next)?;
    let y_b = bd_target(&b.ended, &b.final_bd, &qb_next)?;
    Ok((y_r.detach(), Some(y_b.detach())))
}

/// The actor's loss and the scales it used.
pub struct ActorLoss {
    /// The surrogate to differentiate (its value is `L`).
    pub loss: Tensor,
    pub value: f64,
    /// (c_R, c_D).
    pub scales: (f64, f64),
    /// With `action_gradient: both`, the batch mean of the cosine between
    /// Q_B's push on each action and the exact one (a diagnostic: how well
    /// Q_B knows what the action does to the BDs).
    pub q_bd_alignment: Option<f64>,
}

/// The actor's loss on `obs` / `feats` (module docs).
pub fn actor_loss(
    nets: &Td3Nets,
    h: &Hyper,
    obs: &Tensor,
    feats: &Tensor,
    terms: &Terms,
) -> Result<ActorLoss> {
    let a = nets.act(obs)?;
    let a_in = Var::from_tensor(&a.detach())?;
    let batch = obs.dim(0)? as f64;
    let q_r = forward_frozen(&nets.critic1, &Tensor::cat(&[obs, a_in.as_tensor()], 1)?)?;
    let g_r = action_grad(&q_r, &a_in)?;
    let c_r = scale_of(h, &g_r, batch)?;
    let mut push = (&g_r * c_r)?;
    let mut value = -scalar(&q_r.mean_all()?)? * c_r;
    let (mut c_d, mut q_bd_alignment) = (0.0, None);
    if let Some(d) = terms.diversity.as_ref().filter(|d| !d.is_off()) {
        if let Some((g_d, v_d, align)) = diversity_gradient(nets, h, d, obs, feats, &a_in)? {
            q_bd_alignment = align;
            c_d = scale_of(h, &g_d, batch)?;
            push = (push + (g_d * (d.lambda * c_d))?)?;
            value -= d.lambda * c_d * v_d;
        }
    }
    let mut loss = ((push.detach() * &a)?.sum_all()? * (-1.0 / batch))?;
    if let Some(d) = &terms.dvd {
        loss = (loss + d.loss(&nets.act(&d.probes)?)?)?;
    }
    if let Some(g) = terms.guide {
        let pull = mse(&a, &guide_targets(g, obs, a.shape())?.to_dtype(nets.dtype)?)?;
        value += g.coef * scalar(&pull)?;
        loss = (loss + (pull * g.coef)?)?;
    }
    Ok(ActorLoss {
        loss,
        value,
        scales: (c_r, c_d),
        q_bd_alignment,
    })
}

/// The diversity term's gradient on the actions `a` `[B, A]` and its
/// value (`td3.action_gradient`): Q_B's `∂/∂a Σ_i w_i Q_{B,i}(s, a)`, the
/// exact direct push `Σ_i w_i S_i` (the same for every state), or their
/// sum (then with the alignment of the two, [`ActorLoss::q_bd_alignment`]);
/// `None` when neither is available yet.
fn diversity_gradient(
    nets: &Td3Nets,
    h: &Hyper,
    d: &Diversity,
    obs: &Tensor,
    feats: &Tensor,
    a: &Var,
) -> Result<Option<(Tensor, f64, Option<f64>)>> {
    let mut out: Option<(Tensor, f64)> = None;
    if h.action_gradient.uses_estimator() {
        let weights = d.q_bd_weights.as_deref().unwrap_or(d.weights);
        let w = Tensor::from_vec(weights.to_vec(), (weights.len(), 1), &Device::Cpu)?
            .to_dtype(nets.dtype)?;
        let qb = forward_frozen(&nets.q_bd, &Tensor::cat(&[obs, feats, a.as_tensor()], 1)?)?;
        let div = qb.matmul(&w)?;
        out = Some((action_grad(&div, a)?, scalar(&div.mean_all()?)?));
    }
    if let (true, Some(p)) = (h.action_gradient.uses_exact(), &d.exact) {
        let (rows, width) = a.as_tensor().dims2()?;
        let p = Tensor::from_vec(p.clone(), (1, width), &Device::Cpu)?.to_dtype(nets.dtype)?;
        let g = p.broadcast_as((rows, width))?.contiguous()?;
        // Its value: the BDs' first-order change along the push, per step.
        let v = scalar(&(a.as_tensor() * &g)?.sum(1)?.mean_all()?)?;
        return Ok(Some(match out {
            Some((g_q, v_q)) => {
                let align = mean_cosine(&g_q, &g)?;
                ((g_q + g)?, v_q + v, Some(align))
            }
            None => (g, v, None),
        }));
    }
    Ok(out.map(|(g, v)| (g, v, None)))
}

/// The mean over rows of the cosine between the rows of `x` and `y` `[B, A]`
/// (0 for a zero row).
fn mean_cosine(x: &Tensor, y: &Tensor) -> Result<f64> {
    let dot = (x * y)?.sum(1)?;
    let norms = (x.sqr()?.sum(1)? * y.sqr()?.sum(1)?)?.sqrt()?;
    let (dot, norms): (Vec<f64>, Vec<f64>) = (
        dot.to_dtype(DType::F64)?.to_vec1()?,
        norms.to_dtype(DType::F64)?.to_vec1()?,
    );
    let cos = dot
        .iter()
        .zip(&norms)
        .map(|(d, n)| if *n > 0.0 { d / n } else { 0.0 });
    Ok(cos.sum::<f64>() / dot.len().max(1) as f64)
}

/// The guide's actions on the batch's states, `[B, A]` like `shape`
/// (the guide acts on f32 observations, as in the env).
fn guide_targets(g: &Guide, obs: &Tensor, shape: &candle_core::Shape) -> Result<Tensor> {
    let flat = obs.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    let actions = g.actor.guide_targets(&flat, obs.dim(0)?)?;
    Tensor::from_vec(actions, shape, &Device::Cpu)
}

/// `1 / RMS` of per-sample action gradients `g` `[B, A]` when
/// normalizing (0 for an all-zero gradient), else 1.
fn scale_of(h: &Hyper, g: &Tensor, batch: f64) -> Result<f64> {
    if !h.normalize {
        return Ok(1.0);
    }
    let rms = (scalar(&g.sqr()?.sum_all()?)? / batch).sqrt();
    Ok(if rms > 0.0 { 1.0 / rms } else { 0.0 })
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
