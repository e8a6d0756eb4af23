# QSD-PBT on the continuous torque testbed (Gaussian PPO; BDs: mean torque per motor).
#   cargo run --release -- train examples/torque.yaml
env:
  id: testbed/torque
  num_envs: 8
bd: torque.bd
diversity:
  measure: mean_pairwise
method: qsd-pbt
population: 5
total_steps: 60000
seed: 0
threads: 2
ppo:
  # The testbeds observe time (t / T is in the observation), so their time
  # limit is part of the task and the cut is a true terminal state (Pardo et
  # al. 2018, "Time Limits in RL"); bootstrapping it is for envs that do not
  # observe time (MuJoCo, Atari, CartPole), the default.
  bootstrap_truncated: false
  rollout_steps: 128
  learning_rate: 0.0003
  minibatch_size: 256
  update_epochs: 4
  entropy_coef: 0.0
  init_log_std: -0.5
lambda:
  lambda0: 0.5
  t0: 30000
archive:
  every: 5000
  eval_episodes: 4
