warmup_steps: 20      # control steps before timing (fills contacts, first resets)
steps: 150            # timed control steps of the env, then the same number of raw physics steps
reference: []        # overrides of a reference model measured in the same run, e.g. [env.contact.static_maximal=false]
contact_metrics: false  # the env as training runs it; true = with the per-substep contact metrics of evaluation
