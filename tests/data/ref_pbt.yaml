# A short `method: pbt` run for the backbone-refactor reference test
# (tests/train_reference.rs): 4 agents, exploitation every 1024 agent steps,
# so several exploit rounds copy parameters and Adam state.
env:
  id: testbed/tunnel
  num_envs: 4
bd: ../../bd_specs/tunnel_style.bd
diversity:
  measure: mean_pairwise
method: pbt
population: 4
total_steps: 6144
seed: 7
threads: 2
ppo:
  bootstrap_truncated: false
  rollout_steps: 64
  learning_rate: 0.001
  minibatch_size: 128
  update_epochs: 2
network:
  hidden: [16, 16]
pbt:
  interval: 1024
  truncation: 0.25
archive:
  every: 2048
  eval_episodes: 2
