# Plain PPO on the MuJoCo v4 tasks of CleanRL's published 1M-step table, to tell the task from the
# implementation: paper-ppo-1m's plain PPO runs the v5 tasks, and Walker2d-v5 changed a foot's
# friction (Gymnasium issue #477). Same recipe and settings as paper-ppo-1m; 5 seeds, as CleanRL's
# table is mean ± std over seeds. Results: docs/results.md ("The paper's claims at scale").
name: ppo-parity-v4
description: plain PPO at 1M env steps on Walker2d-v4 and Hopper-v4, against CleanRL's table, 5 seeds
config: "{algo}-{weighting}"
set:
  total_env_steps: 1000000
  eval_every: 10000
  eval_episodes: 10
  threads: 1
grid:
  env: [Walker2d-v4, Hopper-v4]
  algo: [ppo]
  weighting: [none]
  seed: [0, 1, 2, 3, 4]
parallel: 2
checkpoint_every: 102400
published:
  source: CleanRL ppo_continuous_action, 1M env steps, MuJoCo v4 (benchmark tag pr-424)
  method: none
  scores:
    Walker2d-v4: [2287.95, 571.78]
    Hopper-v4: [2382.86, 271.74]
