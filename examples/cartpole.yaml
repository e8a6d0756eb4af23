# QSD-PBT on CartPole-v1 (BDs: mean cart position, push-switch rate).
#   cargo run --release -- train examples/cartpole.yaml
env:
  id: cartpole
  num_envs: 8
bd: ../bd_specs/cartpole_style.bd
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
  # Per BD, the spec's exact action effect where there is one, V_B elsewhere
  # (docs/training.md, "The same push on PPO"). Neither of this spec's BDs
  # has one (a mean position; a switch rate, which no single choice
  # shows), so here it trains as the paper's V_B push.
  action_gradient: split
# QSD-PBT as docs/protocol.md's tuning chose it (docs/training.md, "Choosing
# λ and the diversity target").
lambda:
  lambda0: 0.2
  t0_budget: 1.0          # t0 = total_steps
  target: archive
bd_estimator:
  credit: dense
  gae_lambda: 0.8
archive:
  points: 20               # spread over total_steps (docs/protocol.md version 3)
  eval_episodes: 3
