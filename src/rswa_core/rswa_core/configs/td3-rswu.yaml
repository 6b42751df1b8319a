# TD3 + rswu: paper-scale hyper-parameters (RSWA paper sec. 4.2).
# K=100 for RSWA/RSWU, K=10 for Averaged/Bootstrapped, 1 for the plain algorithm.
# Paper scale needs a GPU or days of CPU: see docs/algorithm.md for the cost per update.
algo: td3
env: Walker2d-v5
seed: 0
total_env_steps: 1000000
warmup_steps: 10000
replay_size: 1000000
eval_every: 5000
eval_episodes: 10
ensemble:
  weighting: rswu
  k: 100
network:
  hidden: [256, 256]
td3:
  actor_lr: 0.0003
  critic_lr: 0.0003
  batch_size: 256
  gamma: 0.99
