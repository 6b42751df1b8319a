# Paper Fig. 3, the ablation: TD3 vs TD3 + RSWU (random weights, no TD-error allocation) vs TD3 + RSWA
# on Walker2d, HalfCheetah, Ant, 4 seeds, 1M env steps, paper hyper-parameters (K=100). Needs a GPU
# (see paper-fig1-td3.yaml for the cost).
name: paper-fig3-ablation
description: Paper Fig. 3 (RSWU ablation), paper scale; needs a GPU
config: "{algo}-{weighting}"
set:
  total_env_steps: 1000000
grid:
  env: [Walker2d-v5, HalfCheetah-v5, Ant-v5]
  algo: [td3]
  weighting: [none, rswu, rswa]
  seed: [0, 1, 2, 3]
parallel: 1
checkpoint_every: 50000
