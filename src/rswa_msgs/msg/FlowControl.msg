# Back-pressure from the learner to the actors (as Reverb's rate limiter does).
# The learner keeps the update-to-data ratio by granting a budget of env steps; actors pause
# publishing once the transitions they sent would exceed their share of it.

std_msgs/Header header
uint64 update_step            # learner updates done
uint64 env_steps              # transitions accepted so far
uint64 env_steps_allowed      # total transitions the learner accepts before it must update more
uint32 num_actors             # live actors sharing the budget
