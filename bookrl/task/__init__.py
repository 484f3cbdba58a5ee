"""The task in the slot frame: state, observation, reward and success terms (batched numpy)."""
