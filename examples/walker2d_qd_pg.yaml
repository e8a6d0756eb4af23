# QD-PG (Pierrot et al. 2022), the QSD-PBT paper's policy-gradient QD
# baseline (Table 1), on its Walker2d task and BDs (Table 7). Needs the
# `mujoco` feature:
#   cargo run --release --features mujoco -- train examples/walker2d_qd_pg.yaml
# A MAP-Elites archive (a CVT over the 7 BDs) of TD3 actors of Table 9's
# shape; each generation the 8 offspring play one round (their transitions
# fill ONE replay buffer), the shared quality and diversity critics train
# on it, 8 parents are drawn from the archive and moved by 100 policy-
# gradient steps each, 4 along each critic, and one deterministic episode
# of each offspring decides whether it enters its cell. The diversity
# reward of a state is the novelty of its action (the paper's "state" BD
# for MuJoCo, appendix C.1) against the archive of state descriptors.
# docs/training.md ("QD-PG") lists the QD-PG/QDax values and what is
# scaled here for a 2-core machine (fewer offspring, a smaller descriptor
# archive).
# Measured on Hopper, not Walker2d (examples/hopper_qd_pg.yaml; 2 busy
# cores, release, the first 10 generations):
# 80k training + 2.6k evaluation env steps in 135 s (~13.5 s a generation,
# ~2 s of it env steps, the rest the shared learner); 13 elites (coverage
# 0.05, QD score 758, max fitness 178). Each generation writes 8
# checkpoints of 2.2 MB and a resume state holding the replay buffer and
# every elite's actor (61 MB after 10 generations, growing with the buffer).
env:
  id: mujoco/walker2d
  num_envs: 1
bd: ../bd_specs/walker2d.bd
diversity:
  measure: mean_pairwise
backbone: td3
method: qd-pg
population: 8
# Env steps per offspring: 50 generations of one 1000-step round.
total_steps: 50000
seed: 0
threads: 2
td3:
  hidden: [256, 256]
  round_steps: 1000
  learning_rate: 0.0003
  batch_size: 256
  buffer_size: 1000000
  gamma: 0.99
  tau: 0.005
  policy_noise: 0.2
  noise_clip: 0.5
  policy_delay: 2
qd_pg:
  critic_steps: 300
  pg_steps: 100
  policy_learning_rate: 0.001
  novelty_neighbours: 5
  descriptor_threshold: 0.1
  # QDax keeps 10 000; each critic step scores a 256-transition batch
  # against every stored descriptor, so 2000 here.
  descriptor_capacity: 2000
qd:
  cvt: 256
archive:
  every: 1000
  eval_episodes: 1
  deterministic: true
