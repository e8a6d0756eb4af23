# The default run: QSD-PBT on the tunnel testbed, ~10 s on 2 cores (after the build).
#   cargo run --release -- train examples/testbed.yaml
#   qsd score runs/testbed/archive.jsonl --diversity runs/testbed/config.yaml --plot runs/testbed/qsd.svg
env:
  id: testbed/tunnel
  num_envs: 8
bd: ../bd_specs/tunnel_style.bd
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
  # The push on the policy (docs/training.md, "The same push on PPO"): for
  # the BDs the action moves directly (direction, fire_rate) the spec's
  # exact effect of every action, for the others (row) V_B.
  action_gradient: split
# QSD-PBT as docs/protocol.md's tuning chose it (docs/training.md, "Choosing
# λ and the diversity target"): eq. 9's adaptive λ with t0 = the budget, the
# push measured against the archive at each agent's quality level, and the
# BD credited as it accrues (exact, from the encoder).
lambda:
  lambda0: 0.75
  t0_budget: 1.0          # t0 = total_steps: λ ends at λ0/e for the best agent
  adaptive: true
  target: archive
bd_estimator:
  credit: dense
  gae_lambda: 0.8
archive:
  points: 20              # spread over total_steps (docs/protocol.md version 3)
  eval_episodes: 4
