# PPO + RSWA (K=100) as the paper writes eq. 4 for it, beside plain PPO, at 1M env steps, 5 seeds:
# each value net regresses to its own GAE return, the loss's weights are redrawn every minibatch
# and have mean 1, and the clip counts the ensemble as one net (ppo.value_targets: own;
# docs/algorithm.md, "PPO"). The plain PPO cells are paper-ppo-1m's, key for key (its config and
# set), so `--recorded docs/results/paper-ppo-1m` runs only the new ones; `rswa report` with the
# same --recorded sets both readings of RSWA beside plain PPO. Walker2d-v5 first, then Ant-v5 (both
# Fig. 1 tasks). Results: docs/results.md ("The paper's claims at scale").
name: paper-ppo-1m-own-targets
description: Paper Fig. 1 (PPO) at 1M env steps, PPO vs PPO+RSWA K=100 with each value net's own target, 5 seeds
config: "{algo}-{weighting}"
set:
  total_env_steps: 1000000
  eval_every: 10000
  eval_episodes: 10
  threads: 1
grid:
  env: [Walker2d-v5, Ant-v5]
  seed: [0, 1, 2, 3, 4]
  algo: [ppo]
  weighting: [rswa]
  ppo.value_targets: [own]
vary:
  method:
    - {weighting: none, ppo.value_targets: shared}
parallel: 2
checkpoint_every: 102400  # 50 rollouts of 2048: a checkpoint falls right after an update
reference: PPO+RSWA value_targets=own
