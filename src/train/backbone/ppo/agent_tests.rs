//! Tests of `agent`: PPO and BD-estimator updates on bandits and synthetic
//! rollouts, guidance, the CNN trunk, and an ignored timing probe.

mod unit {
    use super::super::*;
    use crate::train::nn::{rng_for, Activation};
    use crate::train::sensitivity::ActionGradient;

    /// The update's settings: `ppo`, the default BD estimator, D normalized.
    fn params(ppo: &PpoConfig) -> PpoParams {
        PpoParams {
            ppo: ppo.clone(),
            bd: BdEstimatorConfig::default(),
            normalize_diversity: true,
        }
    }

    fn dims() -> AgentShape {
        AgentShape {
            obs: 2,
            feats: 1,
            bds: 1,
            space: ActSpace::Discrete(2),
            hidden: vec![8],
            act: Activation::Tanh,
            bd_hidden: vec![8],
            bd_act: Activation::Tanh,
            kind: NetKind::Mlp,
        }
    }

    fn p_one(agent: &Agent) -> f64 {
        let out = agent
            .policy
            .forward(&tensor(vec![1.0, 0.5], 1, 2).unwrap(), None)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        let (a, b) = (out[0][0] as f64, out[0][1] as f64);
        1.0 / (1.0 + (a - b).exp())
    }

    /// A bandit: one-step episodes, reward 0, BD = the action id. Rollouts
    /// are sampled from the agent itself.
    fn rollout(agent: &Agent, n: usize, rng: &mut ChaCha8Rng) -> Rollout {
        let mut ro = Rollout::new(1);
        for _ in 0..n {
            let obs = vec![1.0f32, 0.5];
            let (acts, stored, lp) = agent.act(&obs, 1, rng, false).unwrap();
            let a = match acts[0] {
                crate::env::Action::Discrete(a) => a,
                _ => unreachable!(),
            };
            ro.obs.extend(&obs);
            ro.feats.push(0.0);
            ro.actions.extend(stored);
            ro.logp.extend(lp);
            ro.rewards.push(0.0);
            ro.ends.push(true);
            ro.final_bd.push(vec![a as f64]);
            ro.steps += 1;
        }
        ro.last_obs = vec![1.0, 0.5];
        ro.last_feats = vec![0.0];
        ro
    }

    /// PPO for the bandit tests: no entropy bonus, so only the tested term moves the policy.
    fn bandit_ppo() -> PpoConfig {
        PpoConfig {
            learning_rate: crate::train::config::PosF(3e-3),
            entropy_coef: crate::train::config::NonNeg(0.0),
            minibatch_size: crate::train::config::Count(64),
            ..PpoConfig::default()
        }
    }

    /// How far `updates` updates with the push `∂f/∂B = sign` from `how`
    /// move P(a = 1). The exact push reads the rollouts' `sensitivity` (the
    /// bandit's is S = [0, 1] up to a constant: choosing action c makes the
    /// BD c), V_B's push its rollout.
    fn push_bd_with(
        sign: f64,
        how: ActionGradient,
        sensitivity: Option<&[f64]>,
        updates: usize,
    ) -> f64 {
        let ppo = PpoConfig {
            action_gradient: how,
            ..bandit_ppo()
        };
        let mut rng = rng_for(5, &[]);
        let mut agent = Agent::new(dims(), &ppo, &mut rng).unwrap();
        let before = p_one(&agent);
        let push = DiversitySignal {
            lambda: 1.0,
            grad: vec![sign],
        };
        for _ in 0..updates {
            let mut ro = rollout(&agent, 128, &mut rng);
            ro.sensitivity = sensitivity.map(|s| s.to_vec());
            agent
                .update(&ro, &params(&ppo), Some(&push), None, None, &mut rng)
                .unwrap();
        }
        p_one(&agent) - before
    }

    fn push_bd(sign: f64) -> f64 {
        push_bd_with(sign, ActionGradient::Learned, None, 15)
    }

    const BANDIT_S: [f64; 2] = [0.0, 1.0];

    #[test]
    fn the_exact_push_alone_moves_the_bd_along_the_gradient() {
        let exact = ActionGradient::Exact;
        let up = push_bd_with(1.0, exact, Some(&BANDIT_S), 15);
        let down = push_bd_with(-1.0, exact, Some(&BANDIT_S), 15);
        assert!(up > 0.2, "P(a = 1) rose by {up}");
        assert!(down < -0.2, "P(a = 1) fell by {down}");
        // Without S the exact push has nothing to push with; V_B does not
        // push either: the policy stays where reward 0 leaves it.
        let still = push_bd_with(1.0, exact, None, 5);
        assert!(still.abs() < 0.05, "P(a = 1) moved by {still}");
    }

    #[test]
    fn bd_advantage_pushes_the_bd_along_the_gradient() {
        // ∂f/∂B > 0 raises the BD (the share of action 1); < 0 lowers it.
        let up = push_bd(1.0);
        let down = push_bd(-1.0);
        assert!(up > 0.2, "P(a = 1) rose by {up}");
        assert!(down < -0.2, "P(a = 1) fell by {down}");
    }

    #[test]
    fn no_push_no_drift() {
        // Reward 0 and no diversity term: the policy barely moves.
        let ppo = PpoConfig::default();
        let mut rng = rng_for(6, &[]);
        let mut agent = Agent::new(dims(), &ppo, &mut rng).unwrap();
        let before = p_one(&agent);
        for _ in 0..5 {
            let ro = rollout(&agent, 128, &mut rng);
            agent
                .update(&ro, &params(&ppo), None, None, None, &mut rng)
                .unwrap();
        }
        assert!((p_one(&agent) - before).abs() < 0.1);
    }

    /// Episodes of `T` steps on a fixed state (observation [1, t/T], the
    /// encoder feature the share of action 1 so far), reward 0, BD = the
    /// share of action 1 over the episode; the BD rewards are its changes
    /// so far (dense credit), as `Envs::with_dense_bd` reports them.
    fn episodes(agent: &Agent, n: usize, t_max: usize, rng: &mut ChaCha8Rng) -> Rollout {
        let mut ro = Rollout::new(1);
        let (mut t, mut ones, mut so_far) = (0usize, 0usize, 0.0f64);
        for _ in 0..n {
            let obs = vec![1.0f32, t as f32 / t_max as f32];
            let (acts, stored, lp) = agent.act(&obs, 1, rng, false).unwrap();
            let crate::env::Action::Discrete(a) = acts[0] else {
                unreachable!()
            };
            ro.obs.extend(&obs);
            ro.feats
                .push(if t == 0 { 0.0 } else { ones as f32 / t as f32 });
            ro.actions.extend(stored);
            ro.logp.extend(lp);
            ro.rewards.push(0.0);
            (t, ones) = (t + 1, ones + a);
            let now = ones as f64 / t as f64;
            ro.bd_reward.push(vec![now - so_far]);
            so_far = now;
            let end = t == t_max;
            ro.ends.push(end);
            ro.final_bd.push(if end { vec![now] } else { vec![] });
            if end {
                (t, ones, so_far) = (0, 0, 0.0);
            }
            ro.steps += 1;
        }
        ro.last_obs = vec![1.0, t as f32 / t_max as f32];
        ro.last_feats = vec![if t == 0 { 0.0 } else { ones as f32 / t as f32 }];
        ro
    }

    /// P(a = 1) after 10 updates pushing the episode BD (the share of
    /// action 1 over 16-step episodes) by `sign`, with `credit` and BD GAE
    /// λ `gae`.
    fn push_episode_bd(sign: f64, credit: BdCredit, gae: f64) -> f64 {
        let ppo = bandit_ppo();
        let mut rng = rng_for(7, &[]);
        let mut agent = Agent::new(dims(), &ppo, &mut rng).unwrap();
        let before = p_one(&agent);
        let push = DiversitySignal {
            lambda: 1.0,
            grad: vec![sign],
        };
        let mut p = params(&ppo);
        p.bd.credit = credit;
        p.bd.gae_lambda = crate::train::config::Unit(gae);
        for _ in 0..10 {
            let ro = episodes(&agent, 256, 16, &mut rng);
            agent
                .update(&ro, &p, Some(&push), None, None, &mut rng)
                .unwrap();
        }
        p_one(&agent) - before
    }

    /// Dense credit (at the examples' BD GAE λ 0.8) pushes a multi-step BD
    /// along the gradient, and further than terminal credit at the paper's
    /// 0.95 in the same updates: each step's own effect on the share is in
    /// its BD reward, where terminal credit has to learn it through V_B.
    /// Terminal credit cannot take the lower λ: early V_B's differences
    /// then dominate Â_B and the push goes the wrong way.
    #[test]
    fn dense_credit_pushes_an_episode_bd_further_than_terminal_credit() {
        let up = push_episode_bd(1.0, BdCredit::Dense, 0.8);
        let down = push_episode_bd(-1.0, BdCredit::Dense, 0.8);
        assert!(up > 0.3 && down < -0.3, "dense: up {up}, down {down}");
        let terminal = push_episode_bd(1.0, BdCredit::Terminal, 0.95);
        assert!(up > terminal, "dense {up} vs terminal {terminal}");
        let terminal_low = push_episode_bd(1.0, BdCredit::Terminal, 0.8);
        assert!(terminal_low < 0.0, "terminal at λ 0.8: {terminal_low}");
    }

    /// A small agent on 4 stacked 84×84 frames, 3 actions, 2 features and
    /// one BD: one Nature CNN per net, or one shared trunk.
    fn cnn_shape(shared: bool) -> AgentShape {
        AgentShape {
            obs: 4 * 84 * 84,
            feats: 2,
            bds: 1,
            space: ActSpace::Discrete(3),
            hidden: vec![8],
            act: Activation::Relu,
            bd_hidden: vec![8],
            bd_act: Activation::Relu,
            kind: NetKind::NatureCnn {
                frame: [4, 84, 84],
                shared,
            },
        }
    }

    /// Both CNN layouts act and update: one CNN per net (`policy.conv0.w`
    /// first) or one shared CNN (`trunk.conv0.w`, once in the optimizer);
    /// the first kernel moves in an update either way.
    #[test]
    fn nature_cnn_agent_acts_and_updates() {
        for shared in [false, true] {
            let ppo = PpoConfig {
                update_epochs: crate::train::config::Count(1),
                ..PpoConfig::default()
            };
            let mut rng = rng_for(8, &[]);
            let obs_w = 4 * 84 * 84;
            let mut agent = Agent::new(cnn_shape(shared), &ppo, &mut rng).unwrap();
            let names: Vec<String> = agent.named_vars().into_iter().map(|(n, _)| n).collect();
            let convs = names.iter().filter(|n| n.contains(".conv0.w")).count();
            assert_eq!(convs, if shared { 1 } else { 3 }, "{names:?}");
            assert_eq!(
                agent.opt.vars.len(),
                names.len(),
                "each parameter once in Adam"
            );
            let obs: Vec<f32> = (0..2 * obs_w).map(|i| (i % 256) as f32).collect();
            let (acts, stored, logp) = agent.act(&obs, 2, &mut rng, false).unwrap();
            assert_eq!((acts.len(), stored.len(), logp.len()), (2, 2, 2));
            let mut ro = Rollout::new(1);
            ro.steps = 2;
            ro.obs = obs[..2 * obs_w].to_vec();
            ro.feats = vec![0.1, 0.2, 0.3, 0.4];
            ro.actions = stored;
            ro.logp = logp;
            ro.rewards = vec![1.0, 0.0];
            ro.ends = vec![false, true];
            ro.final_bd = vec![vec![], vec![0.5]];
            ro.last_obs = obs[..obs_w].to_vec();
            ro.last_feats = vec![0.0, 0.0];
            let first = |a: &Agent| -> Vec<f32> {
                a.named_vars()[0]
                    .1
                    .as_tensor()
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap()
            };
            let before = first(&agent);
            let ls = agent
                .update(&ro, &params(&ppo), None, None, None, &mut rng)
                .unwrap();
            assert!(
                ls.get("value").unwrap().is_finite() && ls.get("bd").unwrap().is_finite(),
                "{ls:?}"
            );
            assert_ne!(before, first(&agent), "the first conv kernel moved");
            let want = if shared {
                "trunk.conv0.w"
            } else {
                "policy.conv0.w"
            };
            assert_eq!(agent.named_vars()[0].0, want);
        }
    }

    /// With a shared CNN trunk the heads' act-time outputs stand in for the
    /// update's own pass over the rollout: the same values (to the float
    /// order of a 2-row batch against a 4-row one) and, from the same
    /// start, the same update. Without a trunk nothing is kept.
    #[test]
    fn act_time_values_stand_in_for_the_updates_pass() {
        let ppo = PpoConfig {
            update_epochs: crate::train::config::Count(1),
            ..PpoConfig::default()
        };
        let obs_w = 4 * 84 * 84;
        let agent = |shared| Agent::new(cnn_shape(shared), &ppo, &mut rng_for(8, &[])).unwrap();
        let obs: Vec<f32> = (0..4 * obs_w).map(|i| ((i * 7) % 256) as f32).collect();
        let feats = vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
        let rollout = |a: &Agent, rng: &mut ChaCha8Rng| {
            let mut ro = Rollout::new(2);
            for t in 0..2 {
                let (o, f) = (
                    &obs[t * 2 * obs_w..(t + 1) * 2 * obs_w],
                    &feats[t * 4..(t + 1) * 4],
                );
                let ((_, stored, logp), at_act) = a.act_in_rollout(o, f, 2, rng).unwrap();
                ro.actions.extend(stored);
                ro.logp.extend(logp);
                if let Some(x) = at_act {
                    ro.at_act.get_or_insert_with(ActValues::default).extend(x);
                }
            }
            ro.steps = 2;
            ro.obs = obs.clone();
            ro.feats = feats.clone();
            ro.rewards = vec![1.0, 0.0, 0.5, 2.0];
            ro.ends = vec![false, false, true, false];
            ro.final_bd = vec![vec![], vec![], vec![0.5], vec![]];
            ro.last_obs = obs[..2 * obs_w].to_vec();
            ro.last_feats = vec![0.0; 4];
            ro
        };
        assert!(rollout(&agent(false), &mut rng_for(9, &[]))
            .at_act
            .is_none());
        let (mut kept, mut recomputed) = (agent(true), agent(true));
        let ro = rollout(&kept, &mut rng_for(9, &[]));
        let at_act = ro
            .at_act
            .clone()
            .expect("a shared trunk keeps its heads' outputs");
        let (v, b) = kept.values_and_bd(&obs, &feats, 4).unwrap();
        let outputs = kept.policy_outputs(&obs, 4).unwrap();
        let close = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(a, b)| (a - b).abs() < 1e-5);
        assert_eq!(
            (at_act.values.len(), at_act.bd.len(), at_act.outputs.len()),
            (4, 4, 12)
        );
        assert!(
            close(&at_act.values, &v) && close(&at_act.bd, &b),
            "{at_act:?} vs {v:?} {b:?}"
        );
        let out64 = |o: &[f32]| o.iter().map(|&x| x as f64).collect::<Vec<_>>();
        assert!(close(&out64(&at_act.outputs), &out64(&outputs)));
        let mut short = rollout(&recomputed, &mut rng_for(9, &[]));
        short.at_act.as_mut().unwrap().outputs.pop();
        let err = recomputed
            .update(
                &short,
                &params(&ppo),
                None,
                None,
                None,
                &mut rng_for(10, &[]),
            )
            .expect_err("act-time values short of the rollout");
        assert!(
            err.to_string().contains("do not cover its 4 samples"),
            "{err}"
        );
        let without = Rollout {
            at_act: None,
            ..rollout(&recomputed, &mut rng_for(9, &[]))
        };
        let p = params(&ppo);
        kept.update(&ro, &p, None, None, None, &mut rng_for(10, &[]))
            .unwrap();
        recomputed
            .update(&without, &p, None, None, None, &mut rng_for(10, &[]))
            .unwrap();
        for ((name, a), (_, b)) in kept.named_vars().iter().zip(recomputed.named_vars()) {
            let (a, b) = (a.as_tensor(), b.as_tensor());
            let diff = (a - b)
                .unwrap()
                .abs()
                .unwrap()
                .flatten_all()
                .unwrap()
                .max(0)
                .unwrap();
            assert!(diff.to_scalar::<f32>().unwrap() < 1e-5, "{name}");
        }
    }

    /// With no reward signal (every advantage 0, no entropy bonus), the
    /// guidance loss alone moves the bandit policy to the guide's action.
    #[test]
    fn guidance_moves_the_policy_toward_the_guide() {
        let ppo = bandit_ppo();
        let mut rng = rng_for(9, &[]);
        let mut agent = Agent::new(dims(), &ppo, &mut rng).unwrap();
        let before = p_one(&agent);
        // The guide always plays action 1: logits (0, 5).
        let mut losses = vec![];
        for _ in 0..15 {
            let ro = rollout(&agent, 128, &mut rng);
            let guide = GuideTargets {
                coef: 1.0,
                targets: (0..128).flat_map(|_| [0.0f32, 5.0]).collect(),
            };
            let ls = agent
                .update(&ro, &params(&ppo), None, Some(&guide), None, &mut rng)
                .unwrap();
            losses.push(ls.get("guidance").unwrap());
        }
        let after = p_one(&agent);
        assert!(after > before + 0.3, "P(a = 1): {before} -> {after}");
        assert!(losses[14] < losses[0], "guidance loss {losses:?}");
        // And without the guide nothing moves it (the rewards are all 0).
        let mut free = Agent::new(dims(), &ppo, &mut rng_for(9, &[])).unwrap();
        let b0 = p_one(&free);
        for _ in 0..15 {
            let ro = rollout(&free, 128, &mut rng);
            free.update(&ro, &params(&ppo), None, None, None, &mut rng)
                .unwrap();
        }
        assert!((p_one(&free) - b0).abs() < 0.1);
    }

    /// Continuous actions: the guidance loss is the MSE of the Gaussian
    /// means, and following it brings the means to the guide's.
    #[test]
    fn continuous_guidance_pulls_the_means_to_the_guide() {
        let ppo = bandit_ppo();
        let mut rng = rng_for(10, &[]);
        let mut d = dims();
        d.space = ActSpace::Continuous {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        };
        let mut agent = Agent::new(d, &ppo, &mut rng).unwrap();
        let n = 64;
        let obs: Vec<f32> = (0..n * 2).map(|i| (i % 5) as f32 / 5.0).collect();
        let guide = GuideTargets {
            coef: 1.0,
            targets: (0..n).flat_map(|_| [0.5f32, -0.25]).collect(),
        };
        let mse = |agent: &Agent| -> f64 {
            let out = agent.policy_outputs(&obs, n).unwrap();
            out.iter()
                .zip(&guide.targets)
                .map(|(a, b)| ((a - b) as f64).powi(2))
                .sum::<f64>()
                / out.len() as f64
        };
        let before = mse(&agent);
        for _ in 0..30 {
            let (acts, stored, logp) = agent.act(&obs, n, &mut rng, false).unwrap();
            assert_eq!(acts.len(), n);
            let mut ro = Rollout::new(1);
            ro.steps = n;
            ro.obs = obs.clone();
            ro.feats = vec![0.0; n];
            ro.actions = stored;
            ro.logp = logp;
            ro.rewards = vec![0.0; n];
            ro.ends = vec![true; n];
            ro.final_bd = vec![vec![0.0]; n];
            ro.last_obs = obs[..2].to_vec();
            ro.last_feats = vec![0.0];
            let ls = agent
                .update(&ro, &params(&ppo), None, Some(&guide), None, &mut rng)
                .unwrap();
            let g = ls.get("guidance").unwrap();
            assert!(g.is_finite() && g > 0.0);
        }
        let after = mse(&agent);
        assert!(
            after < 0.05 * before,
            "MSE to the guide: {before} -> {after}"
        );
    }

    /// Guidance's frozen copy: the same outputs at first, unmoved when the
    /// original updates.
    #[test]
    fn a_snapshot_is_frozen_against_later_updates() {
        let ppo = bandit_ppo();
        let mut rng = rng_for(12, &[]);
        let mut agent = Agent::new(dims(), &ppo, &mut rng).unwrap();
        let obs = [1.0f32, 0.5];
        let snap = agent.snapshot(&ppo).unwrap();
        assert_eq!(
            snap.policy_outputs(&obs, 1).unwrap(),
            agent.policy_outputs(&obs, 1).unwrap()
        );
        let frozen = snap.policy_outputs(&obs, 1).unwrap();
        let push = DiversitySignal {
            lambda: 1.0,
            grad: vec![1.0],
        };
        for _ in 0..3 {
            let ro = rollout(&agent, 128, &mut rng);
            agent
                .update(&ro, &params(&ppo), Some(&push), None, None, &mut rng)
                .unwrap();
        }
        assert_ne!(agent.policy_outputs(&obs, 1).unwrap(), frozen);
        assert_eq!(snap.policy_outputs(&obs, 1).unwrap(), frozen);
    }

    /// Adam's moments are plain values: were they built from candle's
    /// variable gradients as they come (still linked to the forward graph),
    /// each step's graph would stay alive through the m/v chain — the
    /// default run peaked at 12 GB that way.
    #[test]
    fn adam_moments_hold_no_graph() {
        let ppo = bandit_ppo();
        let mut rng = rng_for(13, &[]);
        let mut agent = Agent::new(dims(), &ppo, &mut rng).unwrap();
        for _ in 0..2 {
            let ro = rollout(&agent, 64, &mut rng);
            agent
                .update(&ro, &params(&ppo), None, None, None, &mut rng)
                .unwrap();
        }
        assert!(agent.opt.t > 0);
        for (k, (m, v)) in agent.opt.m.iter().zip(&agent.opt.v).enumerate() {
            assert!(!m.track_op() && !v.track_op(), "moment {k} carries a graph");
        }
    }

    #[test]
    fn estimator_loss_decreases_toward_a_known_bd() {
        let ppo = PpoConfig::default();
        let mut rng = rng_for(7, &[]);
        let mut d = dims();
        d.bds = 2;
        let mut agent = Agent::new(d, &ppo, &mut rng).unwrap();
        agent.opt.lr = 1e-2;
        let n = 64;
        let obs: Vec<f32> = (0..n * 2).map(|i| (i % 7) as f32 / 7.0).collect();
        let feats: Vec<f32> = (0..n).map(|i| (i % 5) as f32 / 5.0).collect();
        let targets: Vec<f32> = (0..n).flat_map(|_| [0.3f32, 0.8]).collect();
        let first = agent.fit_bd_step(&obs, &feats, &targets, n).unwrap();
        let mut last = first;
        for _ in 0..200 {
            last = agent.fit_bd_step(&obs, &feats, &targets, n).unwrap();
        }
        assert!(last < first * 0.05 && last < 1e-3, "{first} -> {last}");
    }
}

mod bench {
    use super::super::*;
    use crate::train::nn::{rng_for, Activation};

    /// `cargo test --release --lib update_timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn update_timing() {
        let ppo = PpoConfig::default();
        let mut rng = rng_for(1, &[]);
        let dims = AgentShape {
            obs: 4,
            feats: 4,
            bds: 2,
            space: ActSpace::Discrete(2),
            hidden: vec![64, 64],
            act: Activation::Tanh,
            bd_hidden: vec![64, 64],
            bd_act: Activation::Tanh,
            kind: NetKind::Mlp,
        };
        let mut agent = Agent::new(dims, &ppo, &mut rng).unwrap();
        let b = 256;
        let obs = tensor((0..b * 4).map(|i| (i % 13) as f32 / 13.0).collect(), b, 4).unwrap();
        let x = tensor((0..b * 4).map(|i| (i % 11) as f32 / 11.0).collect(), b, 4).unwrap();
        let act = tensor((0..b).map(|i| (i % 2) as f32).collect(), b, 1).unwrap();
        let t = std::time::Instant::now();
        let reps = 50;
        let (mut fwd, mut bwd) = (0.0, 0.0);
        for _ in 0..reps {
            let t0 = std::time::Instant::now();
            let (lp, ent, _) = agent.logp_entropy(&obs, &act).unwrap();
            let v = agent.value.forward(&obs, None).unwrap().squeeze(1).unwrap();
            let bd = agent.bd_est.forward(&obs, Some(&x)).unwrap();
            let loss = ((lp.mean_all().unwrap() + v.sqr().unwrap().mean_all().unwrap()).unwrap()
                + (bd.sqr().unwrap().mean_all().unwrap() - ent).unwrap())
            .unwrap();
            let t1 = std::time::Instant::now();
            fwd += (t1 - t0).as_secs_f64();
            agent.opt.step(&loss, 0.5).unwrap();
            bwd += t1.elapsed().as_secs_f64();
        }
        let per = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "per minibatch step: {:.3} ms (forward+loss {:.3} ms, backward+adam {:.3} ms)",
            per * 1e3,
            fwd / reps as f64 * 1e3,
            bwd / reps as f64 * 1e3
        );
    }
}
