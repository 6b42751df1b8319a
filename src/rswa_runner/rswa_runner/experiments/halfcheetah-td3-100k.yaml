# The paper's Fig. 3 task at 100k env steps: TD3 on HalfCheetah-v5, at equal env steps and at
# about equal compute. The base is TD3 + RSWA K=5 with 2x256 critics (10 critics against plain
# TD3's 2: about 5x the FLOPs per update); the variants are plain TD3 2x256, TD3 + RSWA K=5 with
# 2x128 critics (about plain TD3's FLOPs: `rswa bench flops --spec halfcheetah-td3-100k` counts
# them), and the RSWU ablation K=5 2x256. 5 seeds; each seed's four methods run one after another.
name: halfcheetah-td3-100k
description: HalfCheetah-v5 100k env steps, TD3 vs TD3+RSWA K=5 (2x256 and 2x128) vs RSWU K=5, 5 seeds
config: td3-rswa
set:
  env: HalfCheetah-v5
  total_env_steps: 100000
  eval_every: 5000
  eval_episodes: 10
  ensemble.k: 5
  threads: 1
grid:
  seed: [0, 1, 2, 3, 4]
vary:
  method:
    - {weighting: none, k: 1}
    - {network.hidden: [128, 128]}
    - {weighting: rswu}
parallel: 2
checkpoint_every: 10000
reference: rswa
# Fujimoto et al.'s TD3 learning curves (github.com/sfujim/TD3, learning_curves/HalfCheetah, the
# paper's 10 seeds on HalfCheetah-v1): evaluation 20, at 100k env steps, is the mean return of 10
# deterministic episodes; mean and std (ddof 1) over the seeds. v1 and v5 differ (MuJoCo versions).
published:
  source: Fujimoto et al. 2018, TD3 learning curves, HalfCheetah-v1, 100k env steps, 10 seeds
  method: none
  metric: evaluation
  scores:
    HalfCheetah-v5: [5513.5, 583.6]
