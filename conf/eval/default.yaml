bank: controller_3mm  # a frozen bank (python -m bookrl.banks lists them) or "sampled" (fresh draw from seed + env.*)
n: null               # evaluate the first n conditions (null = all)
policy: checkpoint    # checkpoint | zero (untrained residual = nominal) | random (uniform actions)
release_action: deterministic  # deterministic (tanh of the mean, every column) | sampled: the release column drawn
                               # with the policy's learned std as in training, seeded by (seed, bank row, step);
                               # motion stays deterministic (beyond the paper: experiments/stalls/results/stalls_10M.md)
progress: true        # progress bar on stderr
