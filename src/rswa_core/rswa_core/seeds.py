"""Every random stream of a run comes from its one `seed`; these offsets keep the streams apart."""

LEARNER = 1  # the learner's torch generator: target noise, SAC samples, RSWA weights, PPO minibatches
LOCAL_ACTING = 2  # `rswa train --local`'s acting policy: exploration noise and warm-up actions
REPLAY = 3  # the replay buffer's minibatch indices and Bootstrapped masks
OFFLINE = 4  # the offline (seed_from) buffer's minibatch indices and Bootstrapped masks
EVALUATION = 10_000  # evaluation episode i resets its env with seed + EVALUATION + i
ACTORS = 1_000_000  # distributed actor i: seed + ACTORS + 1000 * i, clear of the evaluation episodes' seeds
LOCAL_RESUME = 10_000_000  # a resumed local run's first reset: seed + LOCAL_RESUME + its env steps


def actor_seed(seed: int, index: int) -> int:
    """Distributed actor `index`'s env and exploration: a range of their own, 1000 apart."""
    return seed + ACTORS + 1000 * index
