mode: ppo_only       # the policy's action is the whole command; no nominal prior
