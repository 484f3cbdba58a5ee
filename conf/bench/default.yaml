warmup_steps: 20      # control steps before timing (fills contacts, first resets)
steps: 150            # timed control steps of the env, then the same number of raw physics steps
