# paper-ppo-1m's plain PPO Walker2d-v5 cells again, uninterrupted, key for key (same config and
# set), on one machine: the clip rate and value diversity that paper-ppo-1m ran before recording,
# and CPU seconds beside paper-ppo-1m-own-targets' RSWA cells. Seeds 0-3 reproduce the recorded
# cells' evaluations to the last digit. The recorded seed 4 was stopped at 480,000 env steps and
# resumed, at a commit whose checkpoint dropped PPO's partial rollout (768 env steps), so its later
# rollouts start elsewhere: the two match through 480k env steps and part from 490k.
# Results: docs/results.md ("The paper's claims at scale").
name: ppo-plain-walker-rerun
config: "{algo}-{weighting}"
set:
  total_env_steps: 1000000
  eval_every: 10000
  eval_episodes: 10
  threads: 1
grid:
  env: [Walker2d-v5]
  seed: [0, 1, 2, 3, 4]
  weighting: [none]
  algo: [ppo]
parallel: 2
checkpoint_every: 102400
