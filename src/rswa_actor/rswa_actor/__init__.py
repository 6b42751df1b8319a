"""rswa actor: environments and the actor node."""
