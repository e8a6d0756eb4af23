//! The TD3 agent: exploration, determinism, PBT copies.

use super::agent::Td3Agent;
use super::config::Td3Config;
use super::nets::Shape;
use super::replay::Transition;
use super::update::Signal;

fn shape() -> Shape {
    Shape {
        obs: 3,
        feats: 2,
        bd: 2,
        low: vec![-1.0, 0.0],
        high: vec![1.0, 2.0],
        hidden: vec![8, 8],
    }
}

fn cfg() -> Td3Config {
    Td3Config {
        hidden: vec![8, 8],
        batch_size: 16,
        buffer_size: 50,
        learning_starts: 20,
        ..Td3Config::default()
    }
}

const SIG: Signal = Signal {
    weights: &[0.5, -0.5],
    lambda: 0.3,
};

/// Feeds `n` synthetic transitions (every 7th ends an episode).
fn feed(agent: &mut Td3Agent, n: usize) -> usize {
    let mut learned = 0;
    for k in 0..n {
        let x = (k as f32 * 0.37).sin();
        let obs = [x, -x, 0.5];
        let a = agent.act(&obs, 1, false).unwrap();
        let a: Vec<f32> = a.iter().map(|&v| v as f32).collect();
        let ended = k % 7 == 6;
        let bd = [x, 1.0 - x];
        let t = Transition {
            obs: &obs,
            feats: &[x, 0.1],
            action: &a,
            reward: x + a[0],
            terminated: k % 14 == 13,
            ended,
            next_obs: &[x + 0.1, -x, 0.5],
            next_feats: &[x, 0.2],
            final_bd: ended.then_some(&bd[..]),
        };
        if agent.observe(&[t], SIG, None).unwrap().is_some() {
            learned += 1;
        }
    }
    learned
}

#[test]
fn random_actions_before_learning_starts_then_noisy_policy_in_bounds() {
    let mut a = Td3Agent::new(&shape(), &cfg(), 1, 0).unwrap();
    let sh = shape();
    let in_bounds = |v: &[f64]| {
        v.iter()
            .enumerate()
            .all(|(k, &x)| x >= sh.low[k % 2] && x <= sh.high[k % 2])
    };
    let before = a.act(&[0.0; 9], 3, false).unwrap();
    assert_eq!(before.len(), 6);
    assert!(in_bounds(&before));
    assert_eq!(feed(&mut a, 19), 0, "no update before learning_starts");
    assert_eq!(
        feed(&mut a, 11),
        11,
        "one gradient step per env step after it"
    );
    assert_eq!(a.learner.updates, 11);
    let greedy = a.act(&[0.2, 0.1, 0.0], 1, true).unwrap();
    let noisy = a.act(&[0.2, 0.1, 0.0], 1, false).unwrap();
    assert!(in_bounds(&greedy) && in_bounds(&noisy));
    assert_ne!(greedy, noisy);
    assert_eq!(greedy, a.act(&[0.2, 0.1, 0.0], 1, true).unwrap());
}

#[test]
fn same_seed_same_agent() {
    let mut a = Td3Agent::new(&shape(), &cfg(), 5, 2).unwrap();
    let mut b = Td3Agent::new(&shape(), &cfg(), 5, 2).unwrap();
    feed(&mut a, 60);
    feed(&mut b, 60);
    assert_eq!(a.buffer, b.buffer);
    for ((n, x), (_, y)) in a
        .learner
        .nets
        .named_tensors()
        .iter()
        .zip(b.learner.nets.named_tensors())
    {
        assert_eq!(
            x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            y.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            "{n}"
        );
    }
    let c = Td3Agent::new(&shape(), &cfg(), 6, 2).unwrap();
    let w = |g: &Td3Agent| {
        g.learner.nets.named_tensors()[0]
            .1
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    assert_ne!(w(&c), w(&Td3Agent::new(&shape(), &cfg(), 5, 2).unwrap()));
}

#[test]
fn pbt_copies_a_td3_agent_completely_and_keeps_the_buffer() {
    let mut top = Td3Agent::new(&shape(), &cfg(), 7, 0).unwrap();
    let mut low = Td3Agent::new(&shape(), &cfg(), 7, 1).unwrap();
    feed(&mut top, 60);
    feed(&mut low, 30);
    top.set_hyper("exploration_noise", 0.3).unwrap();
    top.set_hyper("learning_rate", 1e-3).unwrap();
    assert!(top
        .set_hyper("entropy_coef", 0.1)
        .unwrap_err()
        .contains("no hyperparameter"));
    let own_buffer = low.buffer.clone();
    low.copy_from(&top).unwrap();
    // Every parameter, online and target: actor, critics, Q_B.
    let names: Vec<String> = top
        .learner
        .nets
        .named_tensors()
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    for net in ["actor", "critic1", "critic2", "q_bd"] {
        assert!(names.iter().any(|n| n.starts_with(&format!("{net}."))));
        assert!(names
            .iter()
            .any(|n| n.starts_with(&format!("target.{net}."))));
    }
    for ((n, x), (_, y)) in top
        .learner
        .nets
        .named_tensors()
        .iter()
        .zip(low.learner.nets.named_tensors())
    {
        assert_eq!(
            x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            y.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            "{n}"
        );
    }
    // Both optimizers' moments by name, their step counts and rates.
    for (src, dst) in [
        (&top.learner.actor_opt, &low.learner.actor_opt),
        (&top.learner.critic_opt, &low.learner.critic_opt),
    ] {
        let (s, d) = (src.state().unwrap(), dst.state().unwrap());
        assert_eq!((s.t, s.lr), (d.t, d.lr));
        assert!(s.t > 0);
        for (name, (m, v)) in &s.moments {
            let (dm, dv) = &d.moments[name];
            assert_eq!(
                m.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                dm.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                "m of {name}"
            );
            assert_eq!(
                v.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                dv.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                "v of {name}"
            );
        }
    }
    assert_eq!(low.hyper(), top.hyper());
    // The replay buffer and the env-step count stay with the agent.
    assert_eq!(low.buffer, own_buffer);
    assert_eq!(low.steps, 30);
}

#[test]
fn guidance_pulls_the_actor_toward_the_teacher() {
    use super::agent::Teacher;
    const TARGET: [f32; 2] = [0.8, 1.6];
    let teach = |_: &[f32], n: usize| Ok(TARGET.repeat(n));
    let teacher = Teacher {
        coef: 50.0,
        actions: &teach,
    };
    let run = |guided: bool| {
        let fast = Td3Config {
            learning_rate: 1e-2,
            ..cfg()
        };
        let mut a = Td3Agent::new(&shape(), &fast, 9, 0).unwrap();
        for k in 0..120 {
            let x = (k as f32 * 0.37).sin();
            let obs = [x, -x, 0.5];
            let act: Vec<f32> = a
                .act(&obs, 1, false)
                .unwrap()
                .iter()
                .map(|&v| v as f32)
                .collect();
            let t = Transition {
                obs: &obs,
                feats: &[x, 0.1],
                action: &act,
                reward: 0.0,
                terminated: false,
                ended: false,
                next_obs: &obs,
                next_feats: &[x, 0.1],
                final_bd: None,
            };
            a.observe(&[t], SIG, guided.then_some(&teacher)).unwrap();
        }
        let g = a.act(&[0.3, -0.3, 0.5], 1, true).unwrap();
        ((g[0] - 0.8).powi(2) + (g[1] - 1.6).powi(2)).sqrt()
    };
    let (free, guided) = (run(false), run(true));
    assert!(
        guided < 0.5 * free && guided < 0.2,
        "distance to the teacher: free {free}, guided {guided}"
    );
}

#[test]
fn a_cut_is_terminal_only_when_bootstrap_truncated_is_off() {
    for bootstrap in [true, false] {
        let c = Td3Config {
            bootstrap_truncated: bootstrap,
            ..cfg()
        };
        let mut a = Td3Agent::new(&shape(), &c, 1, 0).unwrap();
        let bd = [0.5, 0.5];
        let t = Transition {
            obs: &[0.0; 3],
            feats: &[0.0; 2],
            action: &[0.0, 1.0],
            reward: 1.0,
            terminated: false,
            ended: true,
            next_obs: &[0.0; 3],
            next_feats: &[0.0; 2],
            final_bd: Some(&bd),
        };
        a.observe(&[t], SIG, None).unwrap();
        let b = a.buffer.gather(&[0]).unwrap();
        let term = b
            .terminated
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert_eq!(term, [if bootstrap { 0.0 } else { 1.0 }]);
        assert_eq!(b.final_bd.to_vec2::<f32>().unwrap(), [[0.5, 0.5]]);
    }
}
