# `make run`: SAC + RSWA (K=5 critics per ensemble) on InvertedPendulum-v5, stopped at the first
# evaluation of 950 or more (Gymnasium's reward_threshold for the task). Chosen from the sweep
# ip-default-sweep; its report and the measured runs of this config are in docs/results.md.
# Where it departs from the paper (sec. 4.2), and why:
# - SAC, not TD3: in the sweep TD3 + RSWA rarely solved the task within the budget; SAC + RSWA always did.
# - K=5, not 100, and 2x64 networks (the paper says only "two hidden layers"; TD3's and SAC's usual
#   2x256 are what the paper-scale configs use): a K=100 update is about 100 plain updates on a CPU,
#   and the larger networks solved in no fewer env steps at several times the cost per update.
# - Learning rates 1e-3, not 3e-4: at 3e-4 no seed solved within the budget.
# - tau 0.05 (the paper gives none; 0.005 is the usual): a critic's value can climb by only about
#   tau per target update, and on this task the policy waits for the value to climb (docs/algorithm.md).
# - threads 1: the learner shares 2 cores with the actors and the recorder, and at this size two
#   OpenMP threads halve its updates/s (docs/distributed.md, "Threads and cores").
# Paper-scale configs: td3-rswa.yaml, sac-rswa.yaml, ...
algo: sac
env: InvertedPendulum-v5
seed: 0
total_env_steps: 20000
stop_at_return: 950
warmup_steps: 1000
replay_size: 100000
eval_every: 1000
eval_episodes: 5
threads: 1
ensemble:
  weighting: rswa
  k: 5
network:
  hidden: [64, 64]
sac:
  actor_lr: 1.0e-3
  critic_lr: 1.0e-3
  alpha_lr: 1.0e-3
  batch_size: 256
  tau: 0.05
