# Paper Fig. 1, SAC column: SAC vs SAC + RSWA / Averaged / Bootstrapped on Walker2d, Ant, Humanoid,
# 4 seeds, 1M env steps, the paper's hyper-parameters (configs/sac-*.yaml: K=100 for RSWA, 10 for
# the ensembles, 2x256, batch 256).
# Cost: a K=100 TD3 update (SAC costs about the same) measured 283-342 ms on this 2-core CPU, so one RSWA cell (1M updates) is
# about 4 CPU-days and this grid months. It needs a GPU: run it where one is (device: auto picks CUDA).
name: paper-fig1-sac
description: Paper Fig. 1 (SAC), paper scale; needs a GPU
config: "{algo}-{weighting}"
set:
  total_env_steps: 1000000
grid:
  env: [Walker2d-v5, Ant-v5, Humanoid-v5]
  algo: [sac]
  weighting: [none, rswa, averaged, bootstrapped]
  seed: [0, 1, 2, 3]
parallel: 1
checkpoint_every: 50000
