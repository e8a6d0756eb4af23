# A short QSD-PBT run on the continuous torque testbed for the reference test
# (tests/train_reference.rs): Gaussian actions, guidance on, and the
# time-limit bootstrap on (the default), so those paths are pinned too.
env:
  id: testbed/torque
  num_envs: 4
bd: ../../bd_specs/torque_style.bd
diversity:
  measure: mean_pairwise
method: qsd-pbt
population: 3
total_steps: 4096
seed: 5
threads: 2
ppo:
  rollout_steps: 64
  learning_rate: 0.0003
  minibatch_size: 128
  update_epochs: 2
  init_log_std: -0.5
network:
  hidden: [16, 16]
lambda:
  lambda0: 0.5
  t0: 3000
guidance:
  weight: 1.0
  below: 0.99
archive:
  every: 1024
  eval_episodes: 2
  deterministic: true
