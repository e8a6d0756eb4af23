# The default run: QSD-PBT on the tunnel testbed, ~10 s on 2 cores (after the build).
#   cargo run --release -- train examples/testbed.yaml
#   qsd score runs/testbed/archive.jsonl --diversity runs/testbed/config.yaml --plot runs/testbed/qsd.svg
env:
  id: testbed/tunnel
  num_envs: 8
bd: testbed.bd
diversity:
  measure: mean_pairwise
method: qsd-pbt
population: 5
total_steps: 60000        # env steps per agent
seed: 0
threads: 2
ppo:
  # The testbeds observe time (t / T is in the observation), so their time
  # limit is part of the task and the cut is a true terminal state (Pardo et
  # al. 2018, "Time Limits in RL"); bootstrapping it is for envs that do not
  # observe time (MuJoCo, Atari, CartPole), the default.
  bootstrap_truncated: false
  rollout_steps: 128
  learning_rate: 0.001
  minibatch_size: 256
  update_epochs: 4
  entropy_coef: 0.01
lambda:
  lambda0: 0.5
  t0: 30000
  adaptive: true
archive:
  every: 5000
  eval_episodes: 4
