//! A TD3 agent's state as named tensors: the parameters (checkpoints:
//! `actor.*` plays the policy), and for `--resume` also both optimizers'
//! moments by parameter name, the counters and the perturbed
//! hyperparameters. The replay buffer goes to its own file
//! ([`super::replay_io`]), written at the same archive points.

use super::agent::Td3Agent;
use super::optim::{AdamState, NamedAdam};
use crate::train::nn::Result;
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;

/// The optimizers' name prefixes in a resume state.
const OPTS: [&str; 2] = ["adam.actor", "adam.critic"];

fn opts(agent: &Td3Agent) -> [&NamedAdam; 2] {
    [&agent.learner.actor_opt, &agent.learner.critic_opt]
}

/// The parameters by name (a checkpoint).
pub fn checkpoint(agent: &Td3Agent) -> Vec<(String, Tensor)> {
    agent.learner.nets.named_tensors()
}

/// Everything a resume restores except the buffer.
pub fn resume_state(agent: &Td3Agent) -> Result<Vec<(String, Tensor)>> {
    let mut out = checkpoint(agent);
    for (prefix, opt) in OPTS.iter().zip(opts(agent)) {
        let st = opt.state()?;
        let mut moments: Vec<_> = st.moments.into_iter().collect();
        moments.sort_by(|a, b| a.0.cmp(&b.0));
        for (name, (m, v)) in moments {
            out.push((format!("{prefix}.{name}.m"), m));
            out.push((format!("{prefix}.{name}.v"), v));
        }
        out.push((
            format!("{prefix}.t"),
            Tensor::new(&[st.t as i64], &Device::Cpu)?,
        ));
        out.push((format!("{prefix}.lr"), Tensor::new(&[st.lr], &Device::Cpu)?));
    }
    let (steps, owed) = agent.counters();
    let ints = [steps as i64, agent.learner.updates as i64];
    out.push(("td3.counters".into(), Tensor::new(&ints[..], &Device::Cpu)?));
    let reals = [owed, agent.exploration_noise];
    out.push(("td3.reals".into(), Tensor::new(&reals[..], &Device::Cpu)?));
    Ok(out)
}

fn get<'a>(map: &'a HashMap<String, Tensor>, name: &str) -> Result<&'a Tensor> {
    map.get(name)
        .ok_or_else(|| candle_core::Error::Msg(format!("the resume state has no `{name}`")))
}

fn ints(map: &HashMap<String, Tensor>, name: &str) -> Result<Vec<i64>> {
    get(map, name)?.to_dtype(DType::I64)?.to_vec1()
}

fn reals(map: &HashMap<String, Tensor>, name: &str) -> Result<Vec<f64>> {
    get(map, name)?.to_dtype(DType::F64)?.to_vec1()
}

/// Restores what [`resume_state`] wrote; a missing or misshapen entry is
/// an error naming it.
pub fn load_resume(agent: &mut Td3Agent, map: &HashMap<String, Tensor>) -> Result<()> {
    agent.learner.nets.load(map)?;
    for (prefix, k) in OPTS.iter().zip(0..) {
        let opt = if k == 0 {
            &agent.learner.actor_opt
        } else {
            &agent.learner.critic_opt
        };
        let mut moments = HashMap::new();
        for name in &opt.names {
            let m = get(map, &format!("{prefix}.{name}.m"))?.clone();
            let v = get(map, &format!("{prefix}.{name}.v"))?.clone();
            moments.insert(name.clone(), (m, v));
        }
        let t = ints(map, &format!("{prefix}.t"))?;
        let lr = reals(map, &format!("{prefix}.lr"))?;
        let (Some(&t), Some(&lr)) = (t.first(), lr.first()) else {
            candle_core::bail!("the resume state's `{prefix}` step count or rate is empty");
        };
        let state = AdamState {
            moments,
            t: t as u64,
            lr,
        };
        if k == 0 {
            agent.learner.actor_opt.load_state(&state)?;
        } else {
            agent.learner.critic_opt.load_state(&state)?;
        }
    }
    let (c, r) = (ints(map, "td3.counters")?, reals(map, "td3.reals")?);
    let (&[steps, updates], &[owed, noise]) = (&c[..], &r[..]) else {
        candle_core::bail!("the resume state's `td3.counters` / `td3.reals` have the wrong length");
    };
    agent.set_counters(steps as u64, owed);
    agent.learner.updates = updates as u64;
    agent.exploration_noise = noise;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::backbone::td3::config::Td3Config;
    use crate::train::backbone::td3::nets::Shape;
    use crate::train::backbone::td3::replay::Transition;
    use crate::train::backbone::td3::update::Signal;
    use crate::train::nn::{load_tensors, save_tensors};

    fn agent(seed: u64) -> Td3Agent {
        let shape = Shape {
            obs: 2,
            feats: 1,
            bd: 1,
            low: vec![-1.0],
            high: vec![1.0],
            hidden: vec![8],
        };
        let cfg = Td3Config {
            hidden: vec![8],
            batch_size: 8,
            buffer_size: 64,
            learning_starts: 10,
            ..Td3Config::default()
        };
        Td3Agent::new(&shape, &cfg, seed, 0).unwrap()
    }

    fn step(a: &mut Td3Agent, k: usize) {
        let x = (k as f32 * 0.7).sin();
        let act: Vec<f32> = a
            .act(&[x, 1.0], 1, false)
            .unwrap()
            .iter()
            .map(|&v| v as f32)
            .collect();
        let ended = k % 5 == 4;
        let bd = [x];
        let t = Transition {
            obs: &[x, 1.0],
            feats: &[0.1],
            action: &act,
            reward: x * act[0],
            terminated: false,
            ended,
            next_obs: &[x + 0.1, 1.0],
            next_feats: &[0.2],
            final_bd: ended.then_some(&bd[..]),
        };
        let sig = Signal {
            weights: &[1.0],
            lambda: 0.2,
        };
        a.observe(&[t], sig, None).unwrap();
    }

    /// Saved and restored (with its buffer) mid-run, an agent continues
    /// exactly as the one that never stopped.
    #[test]
    fn a_resumed_agent_continues_bit_identically() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = agent(1);
        for k in 0..30 {
            step(&mut a, k);
        }
        a.set_hyper("exploration_noise", 0.25).unwrap();
        let state = dir.path().join("agent0.state.safetensors");
        let buf = dir.path().join("agent0.replay.safetensors");
        save_tensors(&state, &resume_state(&a).unwrap()).unwrap();
        super::super::replay_io::save(&buf, &a.buffer).unwrap();
        let mut b = agent(1);
        load_resume(&mut b, &load_tensors(&state).unwrap()).unwrap();
        b.buffer = super::super::replay_io::load(&buf, a.buffer.widths(), 64).unwrap();
        for k in 30..50 {
            step(&mut a, k);
            step(&mut b, k);
        }
        assert_eq!(a.counters(), b.counters());
        for ((n, x), (_, y)) in resume_state(&a)
            .unwrap()
            .iter()
            .zip(resume_state(&b).unwrap())
        {
            let (x, y) = (
                x.to_dtype(DType::F64).unwrap(),
                y.to_dtype(DType::F64).unwrap(),
            );
            assert_eq!(
                x.flatten_all().unwrap().to_vec1::<f64>().unwrap(),
                y.flatten_all().unwrap().to_vec1::<f64>().unwrap(),
                "{n}"
            );
        }
    }

    #[test]
    fn a_missing_entry_is_named() {
        let a = agent(2);
        let mut map: HashMap<String, Tensor> = resume_state(&a).unwrap().into_iter().collect();
        map.remove("adam.critic.q_bd.0.w.v");
        let mut b = agent(2);
        let e = load_resume(&mut b, &map).unwrap_err().to_string();
        assert!(e.contains("adam.critic.q_bd.0.w.v"), "{e}");
        map.remove("target.actor.1.b");
        let e = load_resume(&mut b, &map).unwrap_err().to_string();
        assert!(e.contains("target.actor.1.b"), "{e}");
    }
}
