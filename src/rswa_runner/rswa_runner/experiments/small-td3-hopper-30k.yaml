# Hopper-v5 again, at twice the budget of small-td3-mujoco: at 15k env steps no method had learned
# to hop (returns 150-250), so this asks whether TD3 vs TD3+RSWA changes once TD3 starts to learn.
# Only those two methods, to fit the time left (about 25 min of compute here); same settings otherwise
# (K=5, 2x128, batch 128, 10 evaluation episodes every 1000 steps).
name: small-td3-hopper-30k
description: TD3 vs TD3+RSWA on Hopper-v5, K=5, 30k env steps
config: default
set:
  stop_at_return: null          # every run takes its whole budget
  total_env_steps: 30000
  warmup_steps: 1000
  replay_size: 100000
  eval_every: 1000
  eval_episodes: 10
  ensemble.k: 5
  network.hidden: [128, 128]
  td3.batch_size: 128
  threads: 1
grid:
  env: [Hopper-v5]
  algo: [td3]
  weighting: [none, rswa]
  seed: [0, 1, 2]
parallel: 2
checkpoint_every: 5000
reference: rswa
