# One finished episode.

std_msgs/Header header
string actor_id
string env_id
uint64 episode_id             # per-actor episode counter
uint64 policy_version         # policy in use when the episode ended
float64 episode_return        # undiscounted sum of rewards
uint32 length                 # steps in the episode
uint64 actor_env_steps        # this actor's env step count when it ended
bool evaluation               # true: deterministic evaluation episode, not training data
