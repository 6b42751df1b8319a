# SAC + bootstrapped: paper-scale hyper-parameters (RSWA paper sec. 4.2).
# K=100 for RSWA/RSWU, K=10 for Averaged/Bootstrapped, 1 for the plain algorithm.
# Paper scale needs a GPU or days of CPU: see docs/algorithm.md for the cost per update.
algo: sac
env: Walker2d-v5
seed: 0
total_env_steps: 1000000
warmup_steps: 10000
replay_size: 1000000
eval_every: 5000
eval_episodes: 10
ensemble:
  weighting: bootstrapped
  k: 10
  bootstrap_p: 0.5
network:
  hidden: [256, 256]
sac:
  actor_lr: 0.0003
  critic_lr: 0.0003
  batch_size: 256
  gamma: 0.99
