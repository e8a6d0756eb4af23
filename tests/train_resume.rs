//! Exact resume (issue 26): a run stopped after an archive point and
//! resumed, once or several times, ends with `archive.jsonl`, the metrics
//! (less their timings) and every checkpoint byte-identical to the
//! uninterrupted run. A stop leaves what kill -9 leaves: the resume point
//! of the last archive point on disk, archive and metrics lines after it
//! (which the resume drops), and no process (`scripts/kill9-resume` kills
//! the real binary). The episodes are cut mid-way at the resume points
//! (episode lengths are not multiples of a round), so the envs' states,
//! their RNGs, the encoders and the partial returns all matter.

#[path = "common/reference.rs"]
mod reference;
#[path = "common/runs.rs"]
mod runs;

use qsd::train::Options;
use reference::compare_runs;
use runs::{resuming, run};
use std::path::Path;

/// Trains `src` (in `dir`) uninterrupted as `a`, and as `b` stopped after each of
/// `stops` updates (of that process) and resumed, then compares the two.
fn resumed_equals_uninterrupted(dir: &Path, src: &str, stops: &[u64], what: &str) {
    let a = run(dir, "a", src, &Options::default()).unwrap();
    assert!(a.finished, "{what}");
    let mut opts = Options::default();
    let mut resumes = 0;
    for &k in stops {
        let s = run(
            dir,
            "b",
            src,
            &Options {
                stop_after: Some(k),
                ..opts.clone()
            },
        )
        .unwrap();
        assert!(!s.finished, "{what}: stopped after {k} updates");
        opts = resuming(&s.run_dir);
        resumes += 1;
    }
    let b = run(dir, "b", src, &opts).unwrap();
    assert!(b.finished && resumes == stops.len(), "{what}");
    assert!(b.updates < a.updates, "{what}: the last part resumed");
    compare_runs(&a.run_dir, &b.run_dir, what);
}

/// PPO on the tunnel with 100-step episodes (rounds of 64 steps per env).
fn ppo(dir_method: (&Path, &str)) -> String {
    let (dir, method) = dir_method;
    runs::ppo_config(dir, method, runs::TUNNEL_SPEC, "pbt: { interval: 256 }\n")
        .replace("num_envs: 2 }", "num_envs: 2, max_episode_steps: 100 }")
}

/// The examples' QSD-PBT (issue 22): dense BD credit carries each env's BD
/// so far across the resume, and the archive target its archived BDs.
#[test]
fn the_recommended_qsd_pbt_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let src = ppo((d.path(), "qsd-pbt")).replace(
        "pbt: { interval: 256 }\n",
        "lambda: { lambda0: 0.75, t0_budget: 1.0, target: archive }\n\
         bd_estimator: { credit: dense, gae_lambda: 0.8 }\n",
    );
    assert!(src.contains("credit: dense"), "{src}");
    resumed_equals_uninterrupted(d.path(), &src, &[3, 3], "the recommended qsd-pbt");
}

/// QSD-PBT with PBT's exploitation (`lambda.exploit`, every 0.3 of the
/// budget: 231 steps, so at 256, 512 and 768): the next exploitation step
/// crosses the resume, the exploits show in metrics.jsonl, and without
/// `exploit` there are none.
#[test]
fn qsd_pbt_with_exploitation_resumes_exactly_and_exploits() {
    let d = tempfile::tempdir().unwrap();
    let src = ppo((d.path(), "qsd-pbt")).replace(
        "pbt: { interval: 256 }\n",
        "lambda: { lambda0: 0.5, exploit: true }\npbt: { interval_budget: 0.3 }\n",
    );
    assert!(src.contains("exploit: true"), "{src}");
    resumed_equals_uninterrupted(d.path(), &src, &[1, 3], "qsd-pbt with exploit");
    let exploits = |run: &str| -> Vec<u64> {
        let path = d.path().join("runs").join(run).join("metrics.jsonl");
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter(|v| !v["exploit"].as_array().unwrap().is_empty())
            .map(|v| v["step"].as_u64().unwrap())
            .collect()
    };
    assert_eq!(exploits("a"), [256, 512, 768]);
    let plain = src.replace("exploit: true", "exploit: false");
    run(d.path(), "plain", &plain, &Options::default()).unwrap();
    assert_eq!(exploits("plain"), Vec::<u64>::new());
}

/// The exact action push on PPO (`ppo.action_gradient: both`): the envs'
/// substituted encoders and each agent's running sensitivity cross the
/// resume.
#[test]
fn ppo_with_the_exact_action_push_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let src = ppo((d.path(), "qsd-pbt")).replace(
        "learning_rate: 0.001 }",
        "learning_rate: 0.001, action_gradient: both }",
    );
    assert!(src.contains("action_gradient: both"), "{src}");
    resumed_equals_uninterrupted(d.path(), &src, &[3, 3], "PPO both");
    let metrics = std::fs::read_to_string(d.path().join("runs").join("a").join("metrics.jsonl"));
    assert!(
        metrics.is_ok_and(|m| m.contains("exact_sd")),
        "the exact push took part"
    );
}

/// Each step's own action effect (`ppo.action_effect: step`) on CartPole
/// with its switch-rate spec: the push reaches the BD of consecutive
/// actions, which the episode's `S` cannot (no `exact_sd` under `split`
/// there), and the run resumes exactly (the effects keep no state).
#[test]
fn ppo_with_each_steps_action_effect_pushes_on_a_switch_rate_and_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let spec = std::fs::read_to_string("bd_specs/cartpole_style.bd").unwrap();
    let episode = runs::ppo_config(d.path(), "qsd-pbt", &spec, "")
        .replace("testbed/tunnel", "cartpole")
        .replace(
            "learning_rate: 0.001 }",
            "learning_rate: 0.001, action_gradient: split }",
        );
    let step = episode.replace("split }", "split, action_effect: step }");
    assert!(step.contains("action_effect: step"), "{step}");
    resumed_equals_uninterrupted(d.path(), &step, &[3, 3], "PPO per-step effect");
    let pushed = |run: &str| {
        let path = d.path().join("runs").join(run).join("metrics.jsonl");
        std::fs::read_to_string(path).unwrap().contains("exact_sd")
    };
    assert!(pushed("a"), "the per-step exact push took part");
    run(d.path(), "episode", &episode, &Options::default()).unwrap();
    assert!(!pushed("episode"), "no single all-c episode shows a switch");
}

#[test]
fn ppo_on_the_tunnel_resumes_exactly() {
    for method in ["pbt", "qsd-pbt"] {
        let d = tempfile::tempdir().unwrap();
        let src = ppo((d.path(), method));
        // Stopped at 384 (resume point 256) and at 640 (resume point 512).
        resumed_equals_uninterrupted(d.path(), &src, &[3, 3], &format!("PPO {method}"));
    }
}

/// TD3 on torque with 70-step episodes, 3 envs and 45-step rounds: 135
/// gradient steps a round (69 in the first that learns), so every other
/// round ends between actor steps (`policy_delay` 2) and reports the last
/// actor loss of the round before: the first round after each resume point
/// does (checked to fail when that loss is not restored).
fn td3(dir: &Path, method: &str) -> String {
    runs::td3_config(dir, method, "pbt: { interval: 270 }\n")
        .replace(
            "num_envs: 2, max_episode_steps: 50",
            "num_envs: 3, max_episode_steps: 70",
        )
        .replace("round_steps: 50", "round_steps: 45")
        .replace("total_steps: 600", "total_steps: 810")
        .replace("every: 200", "every: 270")
        .replace("learning_starts: 200", "learning_starts: 204")
}

#[test]
fn td3_on_torque_resumes_exactly() {
    for method in ["qsd-pbt", "pbt"] {
        let d = tempfile::tempdir().unwrap();
        let src = td3(d.path(), method);
        // Stopped at 405 (resume point 270) and at 675 (resume point 540).
        resumed_equals_uninterrupted(d.path(), &src, &[3, 3], &format!("TD3 {method}"));
    }
}

/// The exact action push (`td3.action_gradient`): the envs' shifted
/// encoders and each agent's running sensitivity cross the resume.
#[test]
fn td3_with_the_exact_action_push_resumes_exactly() {
    for how in ["exact", "both"] {
        let d = tempfile::tempdir().unwrap();
        let src = td3(d.path(), "qsd-pbt").replace(
            "round_steps: 45 }",
            &format!("round_steps: 45, action_gradient: {how} }}"),
        );
        assert!(src.contains("action_gradient"), "{src}");
        resumed_equals_uninterrupted(d.path(), &src, &[3, 3], &format!("TD3 {how}"));
    }
}

/// A resume point whose env state is damaged, or missing for one agent,
/// is refused with the agent and the reason, before anything trains.
#[test]
fn a_damaged_or_partial_env_state_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let src = ppo((d.path(), "independent"));
    let stop = Options {
        stop_after: Some(3),
        ..Options::default()
    };
    let s = run(d.path(), "r", &src, &stop).unwrap();
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.run_dir.join("state/state.json")).unwrap())
            .unwrap();
    let file = s
        .run_dir
        .join("state")
        .join(state["tensors"].as_str().unwrap());
    let original = candle_core::safetensors::load(&file, &candle_core::Device::Cpu).unwrap();
    assert!(original.contains_key("envs.a2"), "the env states are saved");
    let rewrite = |edit: &dyn Fn(&mut std::collections::HashMap<String, candle_core::Tensor>)| {
        let mut m = original.clone();
        edit(&mut m);
        candle_core::safetensors::save(&m, &file).unwrap();
        run(d.path(), "r", &src, &resuming(&s.run_dir))
            .unwrap_err()
            .to_string()
    };
    let e = rewrite(&|m| {
        let mut b: Vec<u8> = m["envs.a1"].to_vec1().unwrap();
        b[40] ^= 0x10;
        let n = b.len();
        m.insert(
            "envs.a1".into(),
            candle_core::Tensor::from_vec(b, n, &candle_core::Device::Cpu).unwrap(),
        );
    });
    assert!(
        e.contains("agent 1's env state") && e.contains("damaged"),
        "{e}"
    );
    let e = rewrite(&|m| {
        m.remove("envs.a0");
    });
    assert!(
        e.contains("agent 0's env state") && e.contains("missing"),
        "{e}"
    );
    // Put back, it resumes.
    candle_core::safetensors::save(&original, &file).unwrap();
    assert!(
        run(d.path(), "r", &src, &resuming(&s.run_dir))
            .unwrap()
            .finished
    );
}

/// TD3 with rounds of one vector step on one env: a round whose update
/// makes no actor step (`policy_delay` 2) reports the actor loss of the
/// round before, so the first round after the resume point (at 45: the
/// round to 45 made an actor step, the one to 46 makes none) reports the
/// restored one (checked to fail when it is not restored).
#[test]
fn td3_reports_the_restored_last_actor_loss() {
    let d = tempfile::tempdir().unwrap();
    let src = runs::td3_config(d.path(), "qsd-pbt", "")
        .replace(
            "num_envs: 2, max_episode_steps: 50",
            "num_envs: 1, max_episode_steps: 20",
        )
        .replace("round_steps: 50", "round_steps: 1")
        .replace("learning_starts: 200", "learning_starts: 30")
        .replace("total_steps: 600", "total_steps: 60")
        .replace("every: 200", "every: 45");
    resumed_equals_uninterrupted(d.path(), &src, &[50], "TD3 one-step rounds");
}

/// TD3 on MuJoCo's Hopper (feature `mujoco`): 70-step episodes cut by
/// 50-step rounds, stopped twice.
#[cfg(feature = "mujoco")]
#[test]
fn td3_on_hopper_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/bd_specs/hopper.bd");
    let src = runs::td3_config(d.path(), "qsd-pbt", "")
        .replace(
            "env: { id: testbed/torque, num_envs: 2, max_episode_steps: 50 }",
            "env: { id: mujoco/hopper, num_envs: 2, max_episode_steps: 70 }",
        )
        .replace("bd: t.bd", &format!("bd: {spec}"));
    // Stopped at 300 (resume point 200) and at 400 (resume point 400).
    resumed_equals_uninterrupted(d.path(), &src, &[3, 2], "TD3 on Hopper");
}

/// PPO with the Nature CNN on Atari Boxing (feature `atari`): 50-step
/// episodes cut by 16-step rounds, stopped twice.
#[cfg(feature = "atari")]
#[test]
fn ppo_on_boxing_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/bd_specs/atari_train.bd");
    let src = format!(
        "env: {{ id: atari/boxing, num_envs: 1, max_episode_steps: 50 }}
bd: {spec}
diversity: {{ measure: mean_pairwise }}
method: pbt
population: 2
total_steps: 96
seed: 2
threads: 2
out_dir: {out}
ppo: {{ rollout_steps: 16, minibatch_size: 16, update_epochs: 1 }}
network: {{ kind: nature_cnn }}
pbt: {{ interval: 32 }}
archive: {{ every: 32, eval_episodes: 1 }}
",
        out = d.path().join("runs").display()
    );
    // Stopped at 48 (resume point 32) and at 80 (resume point 64).
    resumed_equals_uninterrupted(d.path(), &src, &[3, 3], "PPO on Boxing");
}
