"""The errors a user's input can raise before any training: each message names what is wrong and why.
One module, so that envs.py and topic_spec.py can both raise them without importing each other."""


class EnvError(ValueError):
    """A bad env id or an env rswa cannot train on."""


class SpecError(EnvError):
    """A bad topic env config (ros:CONFIG.yaml); the message names the file and the key."""
