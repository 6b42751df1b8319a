"""rswa actor: the actor node and its roles (weights client, flow gate, progress)."""
