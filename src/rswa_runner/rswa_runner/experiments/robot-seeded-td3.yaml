# Learning from a robot's own recording: TD3 + RSWA (K=5) on InvertedPendulum-v5, from scratch and
# seeded with the transitions of a bag of the stand-in robot (rswa_sim's MuJoCo InvertedPendulum,
# whose physics, observation and reward are InvertedPendulum-v5's) driven by a noisy scripted
# controller, half of each minibatch drawn from them (offline_ratio 0.5, RLPD). 3 seeds each, one
# budget, each run stopped at a return of 900. Make the bag first (docs/robots.md, "From a robot's
# bag to a seeded run"), at the path below relative to where the experiment runs. Results:
# docs/robots.md.
name: robot-seeded-td3
description: InvertedPendulum-v5, TD3+RSWA K=5 from scratch vs seeded from a robot bag (offline_ratio 0.5)
config: default
set:
  env: InvertedPendulum-v5
  algo: td3
  total_env_steps: 30000
  stop_at_return: 900
  warmup_steps: 1000
  replay_size: 100000
  eval_every: 1000
  eval_episodes: 5
  ensemble.weighting: rswa
  ensemble.k: 5
  network.hidden: [64, 64]
  td3.actor_lr: 1.0e-3
  td3.critic_lr: 1.0e-3
  td3.batch_size: 256
  threads: 1
grid:
  seed: [0, 1, 2]
vary:
  seeding: [{seed_from: runs/robot-demo/robot-transitions, offline_ratio: 0.5}]
parallel: 2
checkpoint_every: 5000
reference: TD3+RSWA offline_ratio=0.5 seed_from=robot-transitions
threshold: 900
