# A short QSD-PBT run across MPI ranks for the reference test (tests/mpi.rs,
# `mpirun -n 2`): 4 agents in two blocks, so the monitor's all-gather, the
# guide sent from the best agent's rank and the gather to rank 0 are pinned.
env:
  id: testbed/tunnel
  num_envs: 2
bd: ../../bd_specs/tunnel_style.bd
diversity:
  measure: mean_pairwise
method: qsd-pbt
population: 4
total_steps: 1536
seed: 9
threads: 1
ppo:
  bootstrap_truncated: false
  rollout_steps: 64
  learning_rate: 0.001
  minibatch_size: 64
  update_epochs: 2
network:
  hidden: [8]
lambda:
  lambda0: 0.5
  t0: 1000
guidance:
  weight: 1.0
  below: 0.99
archive:
  every: 512
  eval_episodes: 1
