# Training statistics, published by the learner at a fixed period.
# NaN means "not available yet" (e.g. no update run, no evaluation done).

std_msgs/Header header
string algorithm              # "td3", "sac" or "ppo"
string weighting              # "rswa", "rswu", "averaged", "bootstrapped" or "none"
uint32 ensemble_size          # K, critics per ensemble
uint64 update_step            # gradient updates done
uint64 env_steps              # transitions accepted from all actors
uint64 policy_version         # latest published PolicyWeights.version
float64 updates_per_s         # over the last stats period
float64 env_steps_per_s       # accepted transitions per second, over the last stats period
float64 update_to_data_ratio  # update_step / env_steps after warm-up
uint64 replay_size            # transitions held in the replay (or rollout) buffer
float64 critic_loss
float64 actor_loss
float64 alpha                 # SAC entropy temperature; NaN for TD3/PPO
float64 q_mean                # mean mixed Q (or V) on the last minibatch
float64 td_error_mean         # per-critic |TD error| of the online critics over the K: mean, std, min, max (any weighting)
float64 td_error_std
float64 td_error_min
float64 td_error_max
float64 approx_kl             # PPO: mean approximate KL of the new policy to the rollout's, over the epochs; NaN else
float64 entropy               # PPO: mean entropy of the policy over the epochs; NaN else
float64 grad_clip_rate        # PPO: share of the last rollout's minibatch steps whose gradient-norm clip cut the step; NaN else
float64 value_diversity       # PPO: std over the K value nets of their values on the last rollout, over the mean |value|; NaN else
float32[] critic_weights      # the K weights w_k of the last update, in critic order (RSWA: sorted by TD error)
float32[] critic_td_errors    # the K online critics' |TD errors| of the last update (RSWA may sort by the target's)
float64 version_lag_mean      # mean (latest version - batch policy_version) of batches accepted in the period
float64 policy_latency_s      # mean over the live actors of their newest policy's age at its arrival (ActorStatus); NaN: none yet
uint32 num_actors             # actors heard from within the heartbeat timeout
uint64 batches_accepted
uint64 batches_rejected       # all reasons together; the reasons are logged
uint64 sequence_gaps          # batches missing per the per-actor sequence numbers
float64 eval_return           # mean return of the last evaluation; NaN before the first
uint64 eval_env_steps         # env_steps at which eval_return was measured
string[] refused_reasons      # TransitionBatch and ActorStatus messages refused by signing, per reason
uint64[] refused_counts       # (unsigned, bad_signature, replayed, wrong_run, no_key); the same index in both
float64 eval_best_return      # highest evaluation return so far; NaN before the first
uint64 eval_best_env_steps    # env_steps at which eval_best_return was measured
float64 stop_at_return        # the run ends after an evaluation >= this; NaN: it runs its whole budget
