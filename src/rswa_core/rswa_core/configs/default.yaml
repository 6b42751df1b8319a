# `make run`: TD3 + RSWA on InvertedPendulum-v5, sized to learn visibly on a 2-core CPU in minutes.
# K is cut from the paper's 100 to 5 so an update takes milliseconds, not 250 ms; the
# paper-scale configs are td3-rswa.yaml etc.
algo: td3
env: InvertedPendulum-v5
seed: 0
total_env_steps: 8000
warmup_steps: 1000
replay_size: 100000
eval_every: 2000
eval_episodes: 5
ensemble:
  weighting: rswa
  k: 5
network:
  hidden: [256, 256]
td3:
  batch_size: 256
