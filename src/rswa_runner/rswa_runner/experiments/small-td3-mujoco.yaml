# The comparison in docs/results.md: TD3 against TD3 + RSWA / RSWU / Averaged / Bootstrapped on two
# MuJoCo tasks, 3 seeds, sized for a 2-core CPU (about 40 min with 2 cells at a time).
# Cut from the paper (sec. 4.2) to fit: K=5 (paper: 100 for RSWA/RSWU, 10 for the ensembles),
# 2x128 networks and batch 128 (paper: two hidden layers, batch 256), 15k env steps (paper: 1M-3M), warm-up 1k.
# Measured here, 1 thread: a TD3+RSWA K=5 step (env step + update) 10 ms, plain TD3 5 ms.
name: small-td3-mujoco
description: TD3 vs TD3+RSWA/RSWU/Averaged/Bootstrapped, K=5, 15k env steps, Hopper and InvertedDoublePendulum
config: default
set:
  stop_at_return: null          # every run takes its whole budget
  total_env_steps: 15000
  warmup_steps: 1000
  replay_size: 100000
  eval_every: 1000
  eval_episodes: 10
  ensemble.k: 5
  network.hidden: [128, 128]
  td3.batch_size: 128
  threads: 1
grid:
  env: [Hopper-v5, InvertedDoublePendulum-v5]
  algo: [td3]
  weighting: [none, rswa, rswu, averaged, bootstrapped]
  seed: [0, 1, 2]
parallel: 2
checkpoint_every: 5000
reference: rswa
