# The sweep the default config (`make run`) was chosen from: InvertedPendulum-v5, one factor at a time
# from a base, 3 seeds per cell, each cell stopped at a return of 950 (Gymnasium's reward_threshold
# for the task) or at 20k env steps. Results and the command: docs/results.md ("The default run").
# The base is SAC + RSWA K=5 on 2x64 networks with learning rates 1e-3, tau 0.005 and a 1k-step
# warm-up; every key it needs is set here, so that it does not follow the default config it chose.
name: ip-default-sweep
description: InvertedPendulum-v5, one factor at a time from SAC+RSWA K=5 2x64; time to a return of 950
config: default
set:
  env: InvertedPendulum-v5
  algo: sac
  total_env_steps: 20000
  stop_at_return: 950
  warmup_steps: 1000
  replay_size: 100000
  eval_every: 1000
  eval_episodes: 5
  ensemble.weighting: rswa
  ensemble.k: 5
  network.hidden: [64, 64]
  sac.actor_lr: 1.0e-3
  sac.critic_lr: 1.0e-3
  sac.alpha_lr: 1.0e-3
  sac.batch_size: 256
  sac.tau: 0.005
  td3.actor_lr: 1.0e-3
  td3.critic_lr: 1.0e-3
  td3.batch_size: 256
  threads: 1
grid:
  seed: [0, 1, 2]
vary:
  algo: [td3]
  network.hidden: [[128, 128], [256, 256]]
  learning rates: [{sac.actor_lr: 3.0e-4, sac.critic_lr: 3.0e-4, sac.alpha_lr: 3.0e-4}]
  sac.batch_size: [128, 512]
  warmup_steps: [300, 5000]
  ensemble.k: [3, 10]
  updates_per_step: [0.5, 2.0]
  weighting: [none]
  ensemble.allocation: [sample]
  ensemble.td_error_source: [online]
  sac.tau: [0.02, 0.05]                     # how fast the targets follow: the value's climb is tau-bound
  network.critic_layer_norm: [true]         # beyond the paper (RLPD, DroQ)
parallel: 2
checkpoint_every: 5000
reference: rswa
threshold: 950
