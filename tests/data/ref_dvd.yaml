# A short `method: dvd` run (PPO) for the reference test
# (tests/train_reference.rs): DvD's probe batch, its all-gathered embeddings
# and the log-det push on the policy loss are pinned.
env:
  id: testbed/tunnel
  num_envs: 4
bd: ../../bd_specs/tunnel_style.bd
diversity:
  measure: mean_pairwise
method: dvd
population: 3
total_steps: 3072
seed: 11
threads: 2
ppo:
  bootstrap_truncated: false
  rollout_steps: 64
  learning_rate: 0.001
  minibatch_size: 128
  update_epochs: 2
network:
  hidden: [16, 16]
dvd:
  probe_states: 64
archive:
  every: 1024
  eval_episodes: 2
