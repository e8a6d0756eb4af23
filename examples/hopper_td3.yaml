# The paper's Hopper task with its TD3 backbone and the state-action BD
# estimator Q_B (section 4.1, eq. 8, Tables 7 and 9). Needs the `mujoco` feature:
#   cargo run --release --features mujoco -- train examples/hopper_td3.yaml
# The paper's budget (Table 9): population 8, 10^6 env steps per agent, replay
# buffer 10^6 and mini-batch 1024 per agent, one gradient step per env step.
# On 2 CPU cores one TD3 update of 256-256 nets takes ~60 ms at batch 256 and
# ~660 ms at batch 1024 (docs/training.md), so this file runs a short budget:
# population 4, 10k steps per agent, batch 256: about 8k updates per agent,
# roughly 30-60 min (estimated from that update cost; not run here). For the
# paper's run set population: 8, total_steps: 1000000, td3.batch_size: 1024,
# td3.learning_starts: 25000, archive.every: 50000.
env:
  id: mujoco/hopper
  num_envs: 1
bd: ../bd_specs/hopper.bd
diversity:
  measure: mean_pairwise
backbone: td3
method: qsd-pbt
population: 4
total_steps: 10000
seed: 0
threads: 2
td3:
  learning_rate: 0.0003
  gamma: 0.99
  tau: 0.005
  exploration_noise: 0.1
  policy_noise: 0.1
  noise_clip: 0.5
  policy_delay: 2
  hidden: [256, 256]
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 2000
  gradient_steps: 1.0
  round_steps: 1000
lambda:
  lambda0: 0.1
  t0: 20000
  adaptive: true
pbt:
  interval: 10000
  truncation: 0.25
archive:
  every: 5000
  eval_episodes: 3
