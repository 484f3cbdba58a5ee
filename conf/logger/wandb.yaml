backend: wandb
project: bookrl
offline: true        # no network here; `wandb sync` the run dir later (set false with a key and network)
