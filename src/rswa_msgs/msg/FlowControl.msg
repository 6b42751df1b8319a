# Back-pressure from the learner to the actors (as Reverb's rate limiter does).
# The learner keeps the update-to-data ratio by granting a budget of env steps; actors pause
# publishing once the transitions they sent reach their share of it. An actor that hears no
# FlowControl for a few seconds (no learner) pauses too.

std_msgs/Header header
uint64 update_step            # learner updates done
uint64 env_steps              # transitions accepted so far
uint64 env_steps_allowed      # total transitions the learner accepts before it must update more
uint64 warmup_steps           # actors act uniformly at random while env_steps < warmup_steps
uint64 total_env_steps        # the run's budget; actors stop stepping once env_steps reaches it
string[] actor_ids            # live actors; for each, the same index in the two arrays below:
int64[] actor_last_sequence   # the newest TransitionBatch.sequence received from it, accepted or
                              # rejected (-1: none yet)
uint64[] actor_steps_granted  # transitions it may send after that batch; then it pauses. Grants are
                              # never taken back, so they add up to at most env_steps_allowed

# Signing (see docs/deployment.md, "Trust on the wire"); all empty or 0 when signing is off.
string run_id                 # the run this budget belongs to
uint64 nonce                  # per sender and topic, strictly increasing (from the wall clock), also across restarts
uint8[] signature             # HMAC-SHA256 of the topic and every other field

uint64[] actor_incarnation    # the incarnation each grant is for (same index as actor_ids): a restarted
                              # actor takes no grant made for its previous start
