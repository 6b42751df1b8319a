# The paper's Fig. 2 at 100k env steps, from states: SAC against SAC + RSWA (K=5) on two DeepMind
# Control tasks, both 2x256 (configs/sac-rswa.yaml), 5 seeds. Every cell is a deterministic --local
# run on one thread. An env step is one control step: rswa repeats no action. Results:
# docs/results.md ("The paper's claims at scale").
name: dmc-sac-100k
description: Paper Fig. 2 (DM Control) at 100k env steps, SAC vs SAC+RSWA K=5 2x256, cheetah-run and finger-spin, 5 seeds
config: sac-rswa
set:
  total_env_steps: 100000
  eval_every: 5000
  eval_episodes: 10
  ensemble.k: 5
  threads: 1
grid:
  env: ["dmc:cheetah-run", "dmc:finger-spin"]
  seed: [0, 1, 2, 3, 4]
vary:
  method:
    - {weighting: none, k: 1}
parallel: 2
checkpoint_every: 10000
reference: rswa
# Published state-based SAC at 100k, evaluation returns, 3 seeds each, std with ddof 1 (recomputed
# from each file's per-seed values; ddof 0 gives 30.4 / 15.0 and 53.3 / 13.5). The step axes differ:
# SimbaV2's env_step counts control steps, with action repeat 2 (50k decisions); TD-MPC2's trainer
# counts one step per decision, with action repeat 2 (200k control steps), if its SAC runs used it.
published:
  - source: SimbaV2 (dojeon-ai/SimbaV2, results/baseline/sac.csv), SAC at env_step 100,000, 3 seeds
    method: none
    metric: evaluation
    scores:
      "dmc:cheetah-run": [177.8, 37.2]
      "dmc:finger-spin": [475.2, 18.4]
  - source: TD-MPC2 (nicklashansen/tdmpc2, results/sac/*.csv), SAC at step 100,000, 3 seeds
    method: none
    metric: evaluation
    scores:
      "dmc:cheetah-run": [310.1, 65.3]
      "dmc:finger-spin": [762.4, 16.5]
