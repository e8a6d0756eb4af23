# EDO-CS (Wang et al. 2021), the QSD-PBT paper's evolutionary baseline
# (Table 1), on its Walker2d task and BDs (Table 7). Needs the `mujoco` feature:
#   cargo run --release --features mujoco -- train examples/walker2d_edo_cs.yaml
# The policies are TD3 actors of Table 9's shape (256-256, tanh actions), so
# `qsd rollout --policy` and `qsd score` read them as the other methods'; the
# agents do not learn by gradient: each generation, 4 parents (one per BD
# cluster) and 4 Gaussian perturbations of each are scored by one
# deterministic evaluation episode, the ES moves each parent, and the
# clustering selection keeps the best of each cluster (docs/training.md,
# "EDO-CS"). A generation is one round: 1 vector step of training play
# (the agents act, learn nothing) and the archive point that scores it, so
# `total_steps` is the number of generations and the env steps that count
# are the evaluation episodes' (up to N × 1000 per generation). Each
# generation is an archive point: N checkpoints of ~1.7 MB (Table 9's TD3
# nets, critics included, which EDO-CS does not use), so 50 generations
# write ~1.7 GB. Measured on Hopper (2 busy cores, 20 generations):
# ~54k evaluation env steps in 80 s, ~35 s of it the rounds (the ES step
# over every parameter) and the rest the archive points.
env:
  id: mujoco/walker2d
  num_envs: 1
bd: ../bd_specs/walker2d.bd
diversity:
  measure: mean_pairwise
backbone: td3
method: edo-cs
population: 20
total_steps: 50
seed: 0
threads: 2
td3:
  hidden: [256, 256]
  round_steps: 1
  buffer_size: 1000
  batch_size: 64
edo_cs:
  clusters: 4
  sigma: 0.02
  step_size: 0.01
  novelty_neighbours: 10
  initial_weight: 1.0
  weight_delta: 0.05
  patience: 10
qd:
  # A CVT archive of 256 cells over the 7 BDs (each in [0, 1] by the spec),
  # for the QD metrics in metrics.jsonl.
  cvt: 256
archive:
  every: 1
  eval_episodes: 1
  deterministic: true
