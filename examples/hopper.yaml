# The paper's Hopper task (section 4.1, Tables 7 and 9) with a PPO backbone
# (the paper uses TD3 for MuJoCo; this trainer has PPO only). Needs the
# `mujoco` cargo feature: `cargo run --release --features mujoco -- train examples/hopper.yaml`.
# Table 9 values: N = 8, Adam 3e-4, γ = 0.99, 256-256 MLPs, λ0 = 0.1,
# PBT every 10k steps with truncation 0.25 (Table 9's t0 = 2e4: below).
env:
  id: mujoco/hopper
  num_envs: 8
bd: ../bd_specs/hopper.bd
diversity:
  measure: mean_pairwise
method: qsd-pbt
population: 8
total_steps: 1000000      # env steps per agent; a smoke run can set 20000
seed: 0
threads: 2
ppo:
  rollout_steps: 256
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  minibatch_size: 1024
  update_epochs: 10
  entropy_coef: 0.0
  init_log_std: -0.5
  # Per BD, the spec's exact action effect where there is one (the mean
  # torques: 1/T per unit of their motor), V_B elsewhere (docs/training.md,
  # "The same push on PPO").
  action_gradient: split
network:
  hidden: [256, 256]
  activation: relu
# docs/protocol.md's rules (docs/training.md, "Choosing λ and the diversity
# target"): t0 relative to the budget (Table 9's fixed t0 = 2e4 leaves λ
# under 1 % of λ0 for most of a 1e6-step run), the push aimed at the
# archive at the agent's quality, the BD credited as it accrues. λ0 is
# Table 9's 0.1: the tunnel's 0.75 (docs/protocol.md version 4) spread the
# population but cost nearly all of the return (docs/protocol-results.md
# section 8).
lambda:
  lambda0: 0.1
  t0_budget: 1.0
  adaptive: true
  target: archive
bd_estimator:
  credit: dense
  gae_lambda: 0.8
pbt:
  interval: 10000
  truncation: 0.25
archive:
  points: 20               # spread over total_steps (docs/protocol.md version 3)
  eval_episodes: 5
