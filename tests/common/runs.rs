//! Tiny training runs shared by the end-to-end trainer tests: the base
//! configs (PPO on `testbed/tunnel`, TD3 on `testbed/torque`), and running
//! one from its YAML text. Tests edit the text (`.replace`, extra sections
//! appended), so the lines here are part of what they assert on (e.g. the
//! `network:` line is line 11 of the PPO config).
// Each test crate uses a part of these.
#![allow(dead_code)]

use qsd::train::{self, Options};
use std::path::Path;

/// The tunnel spec most PPO tests train with.
pub const TUNNEL_SPEC: &str =
    "env testbed/tunnel\nbd direction = count(action has RIGHT) / len\nbd row = mean(y) / 4\n";

/// The torque spec the TD3 tests train with.
pub const TORQUE_SPEC: &str = "env testbed/torque\nbd torque = mean(action) in [-1, 1]\n";

/// PPO on `testbed/tunnel`: 3 agents × 768 steps, `spec` written to `dir/t.bd`,
/// `extra` appended (further sections).
pub fn ppo_config(dir: &Path, method: &str, spec: &str, extra: &str) -> String {
    std::fs::write(dir.join("t.bd"), spec).unwrap();
    format!(
        "env: {{ id: testbed/tunnel, num_envs: 2 }}
bd: t.bd
diversity: {{ measure: mean_pairwise }}
method: {method}
population: 3
total_steps: 768
seed: 3
threads: 2
out_dir: {out}
ppo: {{ rollout_steps: 64, minibatch_size: 64, update_epochs: 2, learning_rate: 0.001 }}
network: {{ hidden: [8] }}
archive: {{ every: 256, eval_episodes: 1 }}
{extra}",
        out = dir.join("runs").display()
    )
}

/// TD3 on `testbed/torque`: 2 agents × 600 steps, [`TORQUE_SPEC`] written to
/// `dir/t.bd`, `extra` appended.
pub fn td3_config(dir: &Path, method: &str, extra: &str) -> String {
    std::fs::write(dir.join("t.bd"), TORQUE_SPEC).unwrap();
    format!(
        "env: {{ id: testbed/torque, num_envs: 2, max_episode_steps: 50 }}
bd: t.bd
diversity: {{ measure: mean_pairwise }}
backbone: td3
method: {method}
population: 2
total_steps: 600
seed: 5
threads: 2
out_dir: {out}
td3: {{ hidden: [16, 16], batch_size: 32, buffer_size: 1000, learning_starts: 200, round_steps: 50 }}
archive: {{ every: 200, eval_episodes: 1 }}
{extra}",
        out = dir.join("runs").display()
    )
}

/// A short PPO run of `method` on testbed/tunnel with `seed` (archived at
/// steps 256, 512, 768), written as `dir/NAME.yaml`; its run directory.
pub fn tunnel_run(dir: &Path, name: &str, method: &str, seed: u64) -> std::path::PathBuf {
    let src = ppo_config(dir, method, TUNNEL_SPEC, "").replace("seed: 3", &format!("seed: {seed}"));
    run(dir, name, &src, &Options::default()).unwrap().run_dir
}

/// Writes `src` to `dir/NAME.yaml` and trains it.
pub fn run(
    dir: &Path,
    name: &str,
    src: &str,
    opts: &Options,
) -> Result<train::Summary, train::TrainError> {
    let path = dir.join(format!("{name}.yaml"));
    std::fs::write(&path, src).unwrap();
    let loaded = train::load(&path).unwrap();
    train::train(&loaded, opts)
}

/// Options that resume the run in `run_dir`.
pub fn resuming(run_dir: &Path) -> Options {
    Options {
        resume: Some(run_dir.to_path_buf()),
        ..Options::default()
    }
}

/// The run's `archive.jsonl`.
pub fn archive(s: &train::Summary) -> String {
    std::fs::read_to_string(s.run_dir.join("archive.jsonl")).unwrap()
}
