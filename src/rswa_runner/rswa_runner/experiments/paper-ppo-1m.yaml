# The paper's Fig. 1, PPO column, at the standard MuJoCo budget of 1M env steps (the paper's curves
# run to 3M), on CleanRL's ppo_continuous_action recipe (configs/ppo-*.yaml): plain PPO, then PPO +
# RSWA with the paper's K=100 value nets, on Walker2d-v5 (a paper task) and Hopper-v5, 5 seeds.
# The plain PPO cells are also the parity check against CleanRL's published
# 1M-step table. Every cell is a deterministic --local run on one thread; on a 2-core AVX2 machine
# a plain cell takes about half an hour and an RSWA cell about an hour. Results: docs/results.md
# ("The paper's claims at scale"). Resume a stopped grid by running the same command again.
name: paper-ppo-1m
description: Paper Fig. 1 (PPO) at 1M env steps, Walker2d-v5 and Hopper-v5, PPO vs PPO+RSWA K=100, 5 seeds
config: "{algo}-{weighting}"
set:
  total_env_steps: 1000000
  eval_every: 10000
  eval_episodes: 10
  threads: 1
# The first key varies slowest: each seed's plain and RSWA cells run side by side, so that a stopped
# grid leaves paired seeds, one task at a time.
grid:
  env: [Walker2d-v5, Hopper-v5]
  seed: [0, 1, 2, 3, 4]
  weighting: [none, rswa]
  algo: [ppo]
parallel: 2
checkpoint_every: 102400  # 50 rollouts of 2048: a checkpoint falls right after an update, losing no rollout
reference: rswa
# CleanRL's ppo_continuous_action at 1M env steps on the MuJoCo v4 tasks, benchmark tag pr-424
# (docs.cleanrl.dev/rl-algorithms/ppo/#ppo_continuous_actionpy): the average episodic return of
# training episodes, mean ± std over seeds. The v5 tasks here differ from v4 in small ways
# (Gymnasium's v5 notes); the report sets plain PPO's training and evaluation returns beside it.
published:
  source: CleanRL ppo_continuous_action, 1M env steps, MuJoCo v4 (benchmark tag pr-424)
  method: none
  scores:
    Walker2d-v5: [2287.95, 571.78]
    Hopper-v5: [2382.86, 271.74]
