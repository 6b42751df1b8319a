"""Every random stream of a run comes from its one `seed`; these offsets keep the streams apart."""

LEARNER = 1  # the learner's torch generator: target noise, SAC samples, RSWA weights, PPO minibatches
LOCAL_ACTING = 2  # `rswa train --local`'s acting policy: exploration noise and warm-up actions
REPLAY = 3  # the replay buffer's minibatch indices and Bootstrapped masks
OFFLINE = 4  # the offline (seed_from) buffer's minibatch indices and Bootstrapped masks
EVALUATION = 10_000  # evaluation episode i resets its env with seed + EVALUATION + i


def actor_seed(seed: int, index: int) -> int:
    """Distributed actor `index`'s env and exploration: far from the run's other streams and each other."""
    return seed + 1000 * (index + 1)
