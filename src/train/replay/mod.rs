//! An off-policy agent's replay buffer (TD3's today; any backbone that
//! learns from stored transitions can keep one): a ring of transitions in
//! flat `f32` columns (one allocation per field, grown on demand up to the
//! capacity, so a 10⁶-transition default costs only what has been stored),
//! filled from the population loop's [`Step`]s, and seeded uniform sampling
//! into a mini-batch of tensors. [`io`] persists it for `--resume`.
//!
//! Every transition keeps what a quality critic and a BD estimator need:
//! the encoder features before and after the step, and both episode flags:
//! `terminated` (the MDP ended: a return estimate does not bootstrap) and
//! `ended` (terminated or cut by the time limit: the episode's BD is
//! defined there, so a BD estimator's target is the final BD).

pub mod io;

use crate::env::Action;
use crate::train::experience::Step;
use candle_core::{Device, Result, Tensor};
use rand::rngs::ChaCha8Rng;
use rand::RngExt;

/// The widths of one transition's fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Widths {
    pub obs: usize,
    /// Encoder features (the BD's sufficient statistics so far).
    pub feats: usize,
    pub act: usize,
    /// L, the number of BD entries.
    pub bd: usize,
}

/// One env step of one env, as the buffer stores it.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    pub obs: &'a [f32],
    pub feats: &'a [f32],
    pub action: &'a [f32],
    pub reward: f32,
    pub terminated: bool,
    /// Terminated or truncated.
    pub ended: bool,
    /// The observation after the action (the final one when the episode
    /// ended here, not the next episode's first).
    pub next_obs: &'a [f32],
    pub next_feats: &'a [f32],
    /// The episode's BD, exactly when `ended`.
    pub final_bd: Option<&'a [f32]>,
}

/// A sampled mini-batch; every tensor has the batch as its first dimension.
#[derive(Debug, Clone)]
pub struct Batch {
    pub obs: Tensor,
    pub feats: Tensor,
    pub action: Tensor,
    /// `[B, 1]`.
    pub reward: Tensor,
    /// `[B, 1]`, 1 where the episode terminated (no Q_R bootstrap).
    pub terminated: Tensor,
    /// `[B, 1]`, 1 where the episode ended (terminated or truncated).
    pub ended: Tensor,
    pub next_obs: Tensor,
    pub next_feats: Tensor,
    /// `[B, L]`, the final BD where `ended`, 0 elsewhere.
    pub final_bd: Tensor,
}

/// The stored columns, in the order [`ReplayBuffer::columns`] lists them.
#[derive(Debug, Clone, Default, PartialEq)]
struct Columns {
    obs: Vec<f32>,
    feats: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    terminated: Vec<f32>,
    ended: Vec<f32>,
    next_obs: Vec<f32>,
    next_feats: Vec<f32>,
    final_bd: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    widths: Widths,
    capacity: usize,
    /// Transitions stored (≤ capacity).
    len: usize,
    /// The slot the next transition goes to.
    cursor: usize,
    /// Transitions pushed in total (for the resume state and reports).
    pushed: u64,
    cols: Columns,
}

impl ReplayBuffer {
    pub fn new(widths: Widths, capacity: usize) -> ReplayBuffer {
        assert!(capacity > 0, "a replay buffer needs a capacity >= 1");
        ReplayBuffer {
            widths,
            capacity,
            len: 0,
            cursor: 0,
            pushed: 0,
            cols: Columns::default(),
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn widths(&self) -> Widths {
        self.widths
    }

    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Stores `t`, overwriting the oldest transition once full.
    pub fn push(&mut self, t: &Transition) -> std::result::Result<(), String> {
        self.check(t)?;
        let w = self.widths;
        let zeros = vec![0.0f32; w.bd];
        let bd = t.final_bd.unwrap_or(&zeros);
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let slot = self.cursor;
        let c = &mut self.cols;
        put(&mut c.obs, slot, t.obs);
        put(&mut c.feats, slot, t.feats);
        put(&mut c.action, slot, t.action);
        put(&mut c.reward, slot, &[t.reward]);
        put(&mut c.terminated, slot, &[flag(t.terminated)]);
        put(&mut c.ended, slot, &[flag(t.ended)]);
        put(&mut c.next_obs, slot, t.next_obs);
        put(&mut c.next_feats, slot, t.next_feats);
        put(&mut c.final_bd, slot, bd);
        self.cursor = (slot + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.pushed += 1;
        Ok(())
    }

    /// Every column of `step` holds a row per env, of this buffer's widths.
    fn check_step(&self, step: &Step) -> std::result::Result<(), String> {
        let (o, f, n) = (self.widths.obs, self.widths.feats, step.envs);
        let rows = [
            ("obs", step.obs.len(), n * o),
            ("feats", step.feats.len(), n * f),
            ("next_obs", step.next_obs.len(), n * o),
            ("next_feats", step.next_feats.len(), n * f),
            ("actions", step.actions.len(), n),
            ("rewards", step.rewards.len(), n),
            ("terminated", step.terminated.len(), n),
            ("truncated", step.truncated.len(), n),
            ("final_bd", step.final_bd.len(), n),
        ];
        match rows.iter().find(|(_, got, want)| got != want) {
            Some((name, got, want)) => Err(format!(
                "a step of {n} envs has {got} {name} values, expected {want}"
            )),
            None => Ok(()),
        }
    }

    fn check(&self, t: &Transition) -> std::result::Result<(), String> {
        let w = self.widths;
        let fields = [
            ("obs", t.obs.len(), w.obs),
            ("feats", t.feats.len(), w.feats),
            ("action", t.action.len(), w.act),
            ("next_obs", t.next_obs.len(), w.obs),
            ("next_feats", t.next_feats.len(), w.feats),
            ("final_bd", t.final_bd.map_or(w.bd, <[f32]>::len), w.bd),
        ];
        if let Some((name, got, want)) = fields.iter().find(|(_, g, w)| g != w) {
            return Err(format!(
                "replay transition: {name} has {got} values, expected {want}"
            ));
        }
        if t.terminated && !t.ended {
            return Err("replay transition: terminated but not ended".into());
        }
        if t.ended != t.final_bd.is_some() {
            return Err("replay transition: a final BD comes exactly with an episode's end".into());
        }
        Ok(())
    }

    /// Stores one vector step of the population loop, a transition per env
    /// in env order, or none of them if one is inconsistent. `cut_is_terminal`: a time-limit cut also counts as
    /// `terminated` (no bootstrap from the cut state, for tasks whose
    /// observation holds the time). Actions must be continuous, of the
    /// buffer's width.
    pub fn push_step(
        &mut self,
        step: &Step,
        cut_is_terminal: bool,
    ) -> std::result::Result<(), String> {
        self.check_step(step)?;
        let (o, f, n) = (self.widths.obs, self.widths.feats, step.envs);
        let mut actions = Vec::with_capacity(n);
        for a in &step.actions {
            let Action::Continuous(a) = a else {
                return Err(
                    "the replay buffer stores continuous actions, got a discrete one".into(),
                );
            };
            actions.push(a.iter().map(|&x| x as f32).collect::<Vec<f32>>());
        }
        let finals: Vec<Option<Vec<f32>>> = step
            .final_bd
            .iter()
            .map(|b| b.as_ref().map(|b| b.iter().map(|&x| x as f32).collect()))
            .collect();
        let transitions: Vec<Transition> = (0..n)
            .map(|k| {
                let ended = step.done(k);
                Transition {
                    obs: &step.obs[k * o..(k + 1) * o],
                    feats: &step.feats[k * f..(k + 1) * f],
                    action: &actions[k],
                    reward: step.rewards[k] as f32,
                    terminated: step.terminated[k] || (ended && cut_is_terminal),
                    ended,
                    next_obs: &step.next_obs[k * o..(k + 1) * o],
                    next_feats: &step.next_feats[k * f..(k + 1) * f],
                    final_bd: finals[k].as_deref(),
                }
            })
            .collect();
        // All or nothing: a bad env's transition stores none of the step.
        transitions.iter().try_for_each(|t| self.check(t))?;
        transitions.iter().try_for_each(|t| self.push(t))
    }

    /// `batch` slots drawn uniformly with replacement from the stored ones
    /// (`random_range`, unbiased); the same `rng` state gives the same batch.
    pub fn sample_indices(&self, batch: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
        assert!(self.len > 0, "sampling an empty replay buffer");
        (0..batch).map(|_| rng.random_range(0..self.len)).collect()
    }

    /// The mini-batch at `idx` (slots as [`Self::sample_indices`] gives them).
    pub fn gather(&self, idx: &[usize]) -> Result<Batch> {
        let w = self.widths;
        let c = &self.cols;
        let t = |col: &[f32], width: usize| gather(col, width, idx);
        Ok(Batch {
            obs: t(&c.obs, w.obs)?,
            feats: t(&c.feats, w.feats)?,
            action: t(&c.action, w.act)?,
            reward: t(&c.reward, 1)?,
            terminated: t(&c.terminated, 1)?,
            ended: t(&c.ended, 1)?,
            next_obs: t(&c.next_obs, w.obs)?,
            next_feats: t(&c.next_feats, w.feats)?,
            final_bd: t(&c.final_bd, w.bd)?,
        })
    }

    pub fn sample(&self, batch: usize, rng: &mut ChaCha8Rng) -> Result<Batch> {
        self.gather(&self.sample_indices(batch, rng))
    }

    /// The columns with their widths, for persisting the buffer.
    pub fn columns(&self) -> Vec<(&'static str, usize, &[f32])> {
        let (w, c) = (self.widths, &self.cols);
        vec![
            ("obs", w.obs, &c.obs),
            ("feats", w.feats, &c.feats),
            ("action", w.act, &c.action),
            ("reward", 1, &c.reward),
            ("terminated", 1, &c.terminated),
            ("ended", 1, &c.ended),
            ("next_obs", w.obs, &c.next_obs),
            ("next_feats", w.feats, &c.next_feats),
            ("final_bd", w.bd, &c.final_bd),
        ]
    }

    /// Rebuilds a buffer from [`Self::columns`], `cursor` and `pushed`;
    /// every column must hold the same number of rows (≤ `capacity`).
    pub fn from_columns(
        widths: Widths,
        capacity: usize,
        cursor: usize,
        pushed: u64,
        mut cols: Vec<(String, Vec<f32>)>,
    ) -> std::result::Result<ReplayBuffer, String> {
        let mut buf = ReplayBuffer::new(widths, capacity);
        let expected: Vec<(&str, usize)> = buf.columns().iter().map(|(n, w, _)| (*n, *w)).collect();
        let mut rows = None;
        let mut take = |name: &str, width: usize| -> std::result::Result<Vec<f32>, String> {
            let k = cols
                .iter()
                .position(|(n, _)| n == name)
                .ok_or_else(|| format!("the column `{name}` is missing"))?;
            let data = cols.swap_remove(k).1;
            let n = data.len().checked_div(width).unwrap_or(0);
            if data.len() != n * width || rows.is_some_and(|r| r != n && width > 0) {
                return Err(format!("the column `{name}` has {} values, not whole rows of {width} for every transition", data.len()));
            }
            if width > 0 {
                rows = Some(n);
            }
            Ok(data)
        };
        let mut got = Vec::new();
        for (name, width) in expected {
            got.push(take(name, width)?);
        }
        let mut it = got.into_iter();
        let mut next = || it.next().unwrap_or_default();
        buf.cols = Columns {
            obs: next(),
            feats: next(),
            action: next(),
            reward: next(),
            terminated: next(),
            ended: next(),
            next_obs: next(),
            next_feats: next(),
            final_bd: next(),
        };
        buf.len = buf.cols.reward.len();
        if buf.len > capacity || cursor >= capacity || (buf.len < capacity && cursor != buf.len) {
            return Err(format!(
                "{} transitions with the cursor at {cursor} do not fit a buffer of {capacity}",
                buf.len
            ));
        }
        buf.cursor = cursor;
        buf.pushed = pushed;
        Ok(buf)
    }

    /// The write position (for persisting).
    pub fn cursor(&self) -> usize {
        self.cursor
    }
}

/// Writes `v` into row `slot` of a column of rows of `v.len()` values,
/// appending while the column is still growing.
fn put(col: &mut Vec<f32>, slot: usize, v: &[f32]) {
    let at = slot * v.len();
    if at == col.len() {
        col.extend_from_slice(v);
    } else {
        col[at..at + v.len()].copy_from_slice(v);
    }
}

fn gather(col: &[f32], width: usize, idx: &[usize]) -> Result<Tensor> {
    let mut out = Vec::with_capacity(idx.len() * width);
    for &i in idx {
        out.extend_from_slice(&col[i * width..(i + 1) * width]);
    }
    Tensor::from_vec(out, (idx.len(), width), &Device::Cpu)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::nn::rng_for;

    const W: Widths = Widths {
        obs: 2,
        feats: 1,
        act: 1,
        bd: 2,
    };

    /// Transition `k`: every field holds values derived from `k`, so a
    /// sampled row names the transition it came from.
    fn push_k(buf: &mut ReplayBuffer, k: usize) {
        let x = k as f32;
        let ended = k % 3 == 2;
        let bd = [x, -x];
        buf.push(&Transition {
            obs: &[x, x + 0.5],
            feats: &[x * 10.0],
            action: &[-x],
            reward: x * 100.0,
            terminated: k % 6 == 5,
            ended,
            next_obs: &[x + 1.0, x + 1.5],
            next_feats: &[x * 10.0 + 1.0],
            final_bd: ended.then_some(&bd[..]),
        })
        .unwrap();
    }

    #[test]
    fn wraps_around_overwriting_the_oldest() {
        let mut buf = ReplayBuffer::new(W, 4);
        for k in 0..6 {
            push_k(&mut buf, k);
        }
        assert_eq!((buf.len(), buf.cursor(), buf.pushed()), (4, 2, 6));
        // Slots 0 and 1 now hold transitions 4 and 5; 2 and 3 still 2 and 3.
        let b = buf.gather(&[0, 1, 2, 3]).unwrap();
        assert_eq!(
            b.reward.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            [400.0, 500.0, 200.0, 300.0]
        );
        assert_eq!(
            b.obs.to_vec2::<f32>().unwrap(),
            [[4.0, 4.5], [5.0, 5.5], [2.0, 2.5], [3.0, 3.5]]
        );
        assert_eq!(
            b.next_feats.to_vec2::<f32>().unwrap(),
            [[41.0], [51.0], [21.0], [31.0]]
        );
        // Flags and final BDs travel with their transition.
        assert_eq!(
            b.terminated
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap(),
            [0.0, 1.0, 0.0, 0.0]
        );
        assert_eq!(
            b.ended.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            [0.0, 1.0, 1.0, 0.0]
        );
        assert_eq!(
            b.final_bd.to_vec2::<f32>().unwrap(),
            [[0.0, 0.0], [5.0, -5.0], [2.0, -2.0], [0.0, 0.0]]
        );
    }

    #[test]
    fn seeded_sampling_is_deterministic_and_covers_the_stored_slots() {
        let mut buf = ReplayBuffer::new(W, 8);
        for k in 0..5 {
            push_k(&mut buf, k);
        }
        let a = buf.sample_indices(200, &mut rng_for(3, &[1]));
        let b = buf.sample_indices(200, &mut rng_for(3, &[1]));
        let c = buf.sample_indices(200, &mut rng_for(3, &[2]));
        assert_eq!(a, b);
        assert_ne!(a, c);
        // Only stored slots, and all of them, come out of 200 draws from 5.
        let mut seen = [0usize; 5];
        for &i in &a {
            seen[i] += 1;
        }
        assert!(seen.iter().all(|&n| n > 10), "{seen:?}");
        let batch = buf.sample(200, &mut rng_for(3, &[1])).unwrap();
        let rewards = batch
            .reward
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let want: Vec<f32> = a.iter().map(|&i| i as f32 * 100.0).collect();
        assert_eq!(rewards, want);
    }

    #[test]
    fn refuses_inconsistent_transitions() {
        let mut buf = ReplayBuffer::new(W, 4);
        let bd = [0.0, 0.0];
        let mut t = Transition {
            obs: &[0.0, 0.0],
            feats: &[0.0],
            action: &[0.0],
            reward: 0.0,
            terminated: false,
            ended: false,
            next_obs: &[0.0],
            next_feats: &[0.0],
            final_bd: None,
        };
        let e = buf.push(&t).unwrap_err();
        assert!(e.contains("next_obs has 1 values, expected 2"), "{e}");
        t.next_obs = &[0.0, 0.0];
        t.ended = true;
        assert!(buf.push(&t).unwrap_err().contains("final BD"));
        t.final_bd = Some(&bd);
        t.ended = false;
        t.terminated = true;
        assert!(buf
            .push(&t)
            .unwrap_err()
            .contains("terminated but not ended"));
        assert!(buf.is_empty());
    }

    /// A loop's vector step becomes one transition per env, in env order:
    /// a cut ends the episode (its BD is the target) and stops the
    /// bootstrap only when asked; a discrete action or a short column is
    /// an error that says which.
    #[test]
    fn a_vector_step_is_one_transition_per_env() {
        let step = Step {
            envs: 2,
            obs: vec![1.0, 2.0, 3.0, 4.0],
            feats: vec![0.5, 0.25],
            actions: vec![
                Action::Continuous(vec![0.1]),
                Action::Continuous(vec![-0.1]),
            ],
            rewards: vec![1.5, -1.5],
            terminated: vec![false, false],
            truncated: vec![false, true],
            next_obs: vec![5.0, 6.0, 7.0, 8.0],
            next_feats: vec![0.75, 1.0],
            final_bd: vec![None, Some(vec![0.5, -0.5])],
            bd_reward: vec![],
            sensitivity: vec![],
            action_effect: vec![],
        };
        for cut_is_terminal in [false, true] {
            let mut buf = ReplayBuffer::new(W, 4);
            buf.push_step(&step, cut_is_terminal).unwrap();
            let b = buf.gather(&[0, 1]).unwrap();
            let col = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            assert_eq!(col(&b.obs), [1.0, 2.0, 3.0, 4.0]);
            assert_eq!(col(&b.next_feats), [0.75, 1.0]);
            assert_eq!(col(&b.action), [0.1, -0.1]);
            assert_eq!(col(&b.reward), [1.5, -1.5]);
            assert_eq!(col(&b.ended), [0.0, 1.0]);
            let cut = if cut_is_terminal { 1.0 } else { 0.0 };
            assert_eq!(col(&b.terminated), [0.0, cut]);
            assert_eq!(col(&b.final_bd), [0.0, 0.0, 0.5, -0.5]);
        }
        let mut buf = ReplayBuffer::new(W, 4);
        let discrete = Step {
            actions: vec![Action::Discrete(1), Action::Discrete(0)],
            ..step.clone()
        };
        let e = buf.push_step(&discrete, false).unwrap_err();
        assert!(e.contains("continuous"), "{e}");
        let short = Step {
            rewards: vec![1.0],
            ..step
        };
        let e = buf.push_step(&short, false).unwrap_err();
        assert!(e.contains("1 rewards values, expected 2"), "{e}");
        assert!(buf.is_empty());
    }

    #[test]
    fn round_trips_through_its_columns() {
        let mut buf = ReplayBuffer::new(W, 4);
        for k in 0..6 {
            push_k(&mut buf, k);
        }
        let cols = buf
            .columns()
            .into_iter()
            .map(|(n, _, d)| (n.to_string(), d.to_vec()))
            .collect();
        let back = ReplayBuffer::from_columns(W, 4, buf.cursor(), buf.pushed(), cols).unwrap();
        assert_eq!(back, buf);
        let mut cols: Vec<(String, Vec<f32>)> = buf
            .columns()
            .into_iter()
            .map(|(n, _, d)| (n.to_string(), d.to_vec()))
            .collect();
        cols[6].1.pop();
        let e = ReplayBuffer::from_columns(W, 4, 2, 6, cols).unwrap_err();
        assert!(e.contains("next_obs"), "{e}");
    }
}
