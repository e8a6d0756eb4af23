# QSD-PBT on CartPole-v1 (BDs: mean cart position, push-switch rate).
#   cargo run --release -- train examples/cartpole.yaml
env:
  id: cartpole
  num_envs: 8
bd: cartpole.bd
diversity:
  measure: mean_pairwise
method: qsd-pbt
population: 4
total_steps: 100000       # env steps per agent
seed: 0
threads: 2
ppo:
  rollout_steps: 128
  learning_rate: 0.00025
  gamma: 0.99
  gae_lambda: 0.95
  minibatch_size: 256
  update_epochs: 4
lambda:
  lambda0: 0.2
  t0: 50000
archive:
  every: 10000
  eval_episodes: 3
---
env: { id: cartpole }
