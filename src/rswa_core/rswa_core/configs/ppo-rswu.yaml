# PPO + rswu: paper-scale hyper-parameters (RSWA paper sec. 4.2).
# K=100 for RSWA/RSWU, K=10 for Averaged/Bootstrapped, 1 for the plain algorithm.
# Paper scale needs a GPU or days of CPU: see docs/algorithm.md for the cost per update.
algo: ppo
env: Walker2d-v5
seed: 0
total_env_steps: 3000000
warmup_steps: 0
replay_size: 1000000
eval_every: 5000
eval_episodes: 10
ensemble:
  weighting: rswu
  k: 100
network:
  hidden: [256, 256]
ppo:
  lr: 0.0003
  gamma: 0.99
