# The learner's policy network, broadcast to actors.
# Parameters are safetensors bytes: a subscriber parses tensors, it never unpickles or executes anything.
# Published reliable + transient-local, so an actor that joins late receives the latest at once.

std_msgs/Header header
uint64 version                # policy version, +1 per publish; 0 is never published
uint64 update_step            # learner update counter when these weights were taken
string algorithm              # "td3", "sac" or "ppo"
string weighting              # "rswa", "rswu", "averaged", "bootstrapped" or "none"
string network_spec           # JSON: {"kind", "obs_dim", "action_dim", "hidden", "action_low", "action_high", ...}; actors rebuild from it and refuse a mismatch
string checksum               # "sha256:<hex>" of the safetensors bytes
uint8[] safetensors           # the actor network's parameters, safetensors format

# Signing (see docs/deployment.md, "Trust on the wire"); all empty or 0 when signing is off.
string run_id                 # the run these weights belong to
uint64 nonce                  # per sender and topic, strictly increasing (from the wall clock), also across restarts
uint8[] signature             # HMAC-SHA256 of the topic and every field above
