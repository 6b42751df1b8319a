# PPO + rswa: paper-scale hyper-parameters (RSWA paper sec. 4.2).
# K=100 for RSWA/RSWU, K=10 for Averaged/Bootstrapped, 1 for the plain algorithm.
# PPO on CleanRL's recipe (ppo.* defaults: normalised observations and rewards, annealed lr, clipped
# value loss, 64x64 networks): docs/results.md measures plain PPO against CleanRL's published table.
algo: ppo
env: Walker2d-v5
seed: 0
total_env_steps: 3000000
warmup_steps: 0
replay_size: 1000000
eval_every: 5000
eval_episodes: 10
ensemble:
  weighting: rswa
  k: 100
network:
  hidden: [64, 64]  # CleanRL's ppo_continuous_action (the paper says only "two hidden layers")
ppo:
  lr: 0.0003
  gamma: 0.99
