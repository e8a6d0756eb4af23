# A short TD3 `method: qsd-pbt` run for the reference test
# (tests/train_reference.rs): the replay buffer, twin critics, Q_B and the
# eq. 8 push through it, and guidance toward the best agent are pinned.
env:
  id: testbed/torque
  num_envs: 2
  max_episode_steps: 50
bd: ../../bd_specs/torque_style.bd
diversity:
  measure: mean_pairwise
backbone: td3
method: qsd-pbt
population: 3
total_steps: 1200
seed: 3
threads: 2
td3:
  hidden: [16, 16]
  batch_size: 32
  buffer_size: 1000
  learning_starts: 200
  round_steps: 50
lambda:
  lambda0: 0.5
  t0: 3000
guidance:
  weight: 1.0
  below: 0.99
archive:
  every: 400
  eval_episodes: 1
