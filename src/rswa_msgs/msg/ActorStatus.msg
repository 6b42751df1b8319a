# Heartbeat and status of one actor, published at a fixed period.

uint8 STATE_WARMUP=0          # acting at random before the first policy / warm-up steps
uint8 STATE_RUNNING=1         # acting with a received policy
uint8 STATE_PAUSED=2          # paused by flow control (too far ahead of the learner) or no learner seen
uint8 STATE_STOPPING=3

std_msgs/Header header
string actor_id
string env_id
uint8 state
uint64 policy_version         # version of the policy in use (0: none yet)
uint64 env_steps              # steps taken by this actor
uint64 episodes               # episodes finished by this actor
uint64 last_sequence          # sequence number of the last TransitionBatch sent
uint32 batch_size             # steps in a full TransitionBatch; the learner grants in multiples of it
float64 env_steps_per_s       # over the last status period
float64 last_episode_return   # NaN before the first episode ends
float64 mean_episode_return   # over the last 10 episodes; NaN before the first
uint64 weights_rejected       # PolicyWeights refused (bad checksum, foreign spec, corrupt bytes)
string last_rejection         # why the last PolicyWeights was refused; empty if none
string[] refused_reasons      # PolicyWeights and FlowControl refused by signing, per reason (unsigned,
uint64[] refused_counts       # bad_signature, replayed, wrong_run, no_key); the same index in both

# Signing (see docs/deployment.md, "Trust on the wire"): a learner with a key grants budget only to
# actors whose heartbeats verify. All empty or 0 when signing is off.
string run_id
uint64 nonce                  # per actor, strictly increasing (from the wall clock), also across restarts
uint8[] signature             # HMAC-SHA256 of the topic and every other field

uint64 incarnation            # this start of the actor process (TransitionBatch.incarnation)
float64 policy_latency_s      # the newest policy's age at its arrival: its header stamp to the actor's receipt; NaN before the first
