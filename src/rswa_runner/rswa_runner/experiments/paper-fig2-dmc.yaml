# Paper Fig. 2: TD3, SAC and PPO with and without RSWA on four DeepMind Control tasks, 3M env steps,
# 4 seeds, the paper's hyper-parameters (configs/{algo}-{weighting}.yaml). The paper's other 8 DMC
# tasks are in its appendix; add them to grid.env. Needs a GPU (see paper-fig1-td3.yaml for the cost).
name: paper-fig2-dmc
description: Paper Fig. 2 (DM Control), paper scale; needs a GPU
config: "{algo}-{weighting}"
set:
  total_env_steps: 3000000
grid:
  env: ["dmc:cartpole-three_poles", "dmc:cheetah-run", "dmc:finger-spin", "dmc:finger-turn_hard"]
  algo: [td3, sac, ppo]
  weighting: [none, rswa]
  seed: [0, 1, 2, 3]
parallel: 1
checkpoint_every: 100000
