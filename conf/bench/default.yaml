mode: env             # env: the TorchRL env against the raw physics bound | train: PPO batches end to end (bench_train)
warmup_steps: 20      # control steps before timing (fills contacts, first resets)
steps: 150            # timed control steps of the env, then the same number of raw physics steps
reference: []        # overrides of a reference model measured in the same run: 'bench.reference=["env.contact.static_maximal=false"]'
repeats: 2           # each configuration measured this many times, alternating with the reference; best figure kept
contact_metrics: false  # the env as training runs it; true = with the per-substep contact metrics of evaluation
dynamic_steps: 50     # env mode: also time this many steps with movable neighbours (dynamic_tps); 0 = skip
train_batches: 3      # train mode: timed PPO batches per curriculum stage (one more per stage is warm-up)
