"""rswa actor: the actor node and its roles (adder, weights client, flow gate, progress)."""
