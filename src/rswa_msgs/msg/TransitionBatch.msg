# A batch of consecutive environment steps from one actor.
# Transitions always travel in batches: in rclpy the per-message cost, not the bytes, is the limit.
# Per-step arrays are flat and row-major: step i of obs is obs[i*obs_dim:(i+1)*obs_dim].
# Schema version 3 (2 plus the incarnation). Fields are only ever appended, so old bags stay readable.

std_msgs/Header header        # stamp: when the batch was published; frame_id unused
string actor_id               # unique per actor process, e.g. "actor-0"
uint64 sequence               # per-actor batch counter, starts at 0, +1 per batch: the learner detects loss and duplicates
uint64 policy_version         # version of the PolicyWeights that produced these actions (0: warm-up random actions)
string env_id                 # e.g. "InvertedPendulum-v5" or "dmc:cheetah-run"
uint32 obs_dim                # length of one observation
uint32 action_dim             # length of one action
uint32 num_steps              # number of transitions in this batch
float32[] obs                 # [num_steps * obs_dim] observation s_t
float32[] action              # [num_steps * action_dim] action a_t, in the env's action units
float32[] reward              # [num_steps] reward r_t
float32[] next_obs            # [num_steps * obs_dim] observation s_{t+1} (the true final obs when the episode ended)
uint8[] terminated            # [num_steps] 1 when s_{t+1} is terminal (no bootstrap)
uint8[] truncated             # [num_steps] 1 when the episode was cut by a time limit (bootstrap from s_{t+1})
float32[] log_prob            # [num_steps] behaviour log pi(a_t|s_t) for PPO; empty when not recorded
uint64[] episode_id           # [num_steps] per-actor episode counter of each step

# Signing (schema 2; see docs/deployment.md, "Trust on the wire"); empty or 0 when signing is off.
string run_id                 # the run these transitions belong to
uint64 nonce                  # per actor, strictly increasing (from the wall clock), also across restarts
uint8[] signature             # HMAC-SHA256 of the topic and every other field

# Schema 3: which start of the actor process sent it. The learner counts sequences per (actor_id,
# incarnation): a restarted actor rejoins under its own id from sequence 0, and its old incarnation's
# late batches are refused (stale_incarnation). 0: an actor from before schema 3.
uint64 incarnation            # set once per process start: its wall-clock start time in ns
