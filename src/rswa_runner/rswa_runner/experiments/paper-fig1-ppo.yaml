# Paper Fig. 1, PPO column: PPO vs PPO + RSWA / Averaged on Walker2d, Ant, Humanoid, 4 seeds, 3M env
# steps, the paper's hyper-parameters (configs/ppo-*.yaml). Bootstrapped does not apply to PPO
# (paper sec. 4.3). PPO's K=100 value ensemble is cheaper than TD3's critics (few updates per env
# step), but 3M env steps per cell still take days on this 2-core CPU; run it where a GPU is.
name: paper-fig1-ppo
description: Paper Fig. 1 (PPO), paper scale; needs a GPU or days of CPU
config: "{algo}-{weighting}"
set:
  total_env_steps: 3000000
grid:
  env: [Walker2d-v5, Ant-v5, Humanoid-v5]
  algo: [ppo]
  weighting: [none, rswa, averaged]
  seed: [0, 1, 2, 3]
parallel: 1
checkpoint_every: 100000
