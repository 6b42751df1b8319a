"""Acting: the policy on the CPU, the envs (MuJoCo, DeepMind Control, a robot's topics) and the loop that steps them."""
