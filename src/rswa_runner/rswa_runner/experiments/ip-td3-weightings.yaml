# RSWA against plain TD3 on InvertedPendulum-v5: plain TD3, TD3 + Averaged, TD3 + RSWU and TD3 + RSWA
# (K=5), 5 seeds each, a budget of 30k env steps, each run stopped at a return of 950; what is
# compared is the time to that return. Results and the explanation: docs/results.md and
# docs/algorithm.md ("RSWA against plain TD3 on InvertedPendulum").
name: ip-td3-weightings
description: InvertedPendulum-v5, TD3 vs TD3+Averaged/RSWU/RSWA K=5, 5 seeds, 30k env steps
config: default
set:
  env: InvertedPendulum-v5
  algo: td3
  total_env_steps: 30000
  stop_at_return: 950
  warmup_steps: 1000
  replay_size: 100000
  eval_every: 1000
  eval_episodes: 5
  ensemble.k: 5
  network.hidden: [64, 64]
  td3.actor_lr: 1.0e-3
  td3.critic_lr: 1.0e-3
  td3.batch_size: 256
  threads: 1
grid:
  weighting: [none, averaged, rswu, rswa]
  seed: [0, 1, 2, 3, 4]
parallel: 2
checkpoint_every: 5000
reference: rswa
threshold: 950
