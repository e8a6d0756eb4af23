# The paper's IceHockey task (section 4.2, Tables 2, 8 and 10). Needs the `atari`
# cargo feature: `cargo run --release --features atari -- train examples/ice_hockey.yaml`.
# Table 10 values: N = 10, Adam 1e-4, γ = 0.99, GAE 0.95, clip 0.2, c1 = 0.5,
# log reward shaping, mini-batch 256 per agent, λ0 = 0.1, t0 = 5e5, PBT every
# 20k steps with truncation 0.2. Networks: the Nature-DQN CNN on the 4×84×84
# frame stack (docs/training.md).
# Paper budget: the paper trains on 700 CPUs and 8 GPUs and states no total;
# Table 2 gives R_max = 40 here and #step (k env steps per agent until the
# population's mean reaches 0.9 R_max) of 551 ± 100, 520 ± 152, 443 ± 42, 404 ± 61
# (PPO, PBT, DvD-PPO, QSD-PBT); `total_steps: 1000000` covers every #step of
# Table 2 (the largest is 902 k). On 2 cores the budget below is a smoke run:
# 10 agents × 20 000 steps at ≈ 50 env steps/s (the shared CNN,
# docs/training.md) is about an hour. docs/evaluation.md has the time a full
# reproduction would take and how to score it (`qsd score RUN...`).
# Spec: Table 8 with its logs guarded for training; bd_specs/atari.bd is Table
# 8 as written, for evaluation (same BD names, same values where finite).
env:
  id: atari/ice_hockey
  num_envs: 4
  sticky: 0.25
bd: ../bd_specs/atari_train.bd   # Table 8, guarded (the file says how)
diversity:
  measure: mean_pairwise
method: qsd-pbt
population: 10
total_steps: 20000        # smoke-run budget per agent on 2 cores
seed: 0
threads: 2
ppo:
  rollout_steps: 128
  learning_rate: 0.0001
  gamma: 0.99
  gae_lambda: 0.95
  clip: 0.2
  value_coef: 0.5
  reward_shaping: log
  minibatch_size: 256
  update_epochs: 4
  # Per BD, the spec's exact action effect where there is one (the FIRE,
  # LEFT/RIGHT and UP/DOWN counts: each choice's own effect), V_B elsewhere
  # (docs/training.md, "The same push on PPO").
  action_gradient: split
network: { kind: nature_cnn }   # frame: [4, 84, 84] by default
# docs/protocol.md's rules, as hopper.yaml (docs/training.md, "Choosing λ
# and the diversity target"): t0 relative to the budget (Table 10's fixed
# t0 = 5e5 is the paper's: `t0: 500000` in place of `t0_budget`), the push
# aimed at the archive at the agent's quality, the BD credited as it
# accrues. λ0 is Table 10's 0.1.
lambda:
  lambda0: 0.1
  t0_budget: 1.0
  adaptive: true
  target: archive
bd_estimator:
  credit: dense
  gae_lambda: 0.8
pbt:
  interval: 20000
  truncation: 0.2
archive:
  points: 20               # spread over total_steps (docs/protocol.md version 3)
  eval_episodes: 2
