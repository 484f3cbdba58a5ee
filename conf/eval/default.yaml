bank: controller_3mm  # a frozen bank (python -m bookrl.banks lists them) or "sampled" (fresh draw from seed + env.*)
n: null               # evaluate the first n conditions (null = all)
policy: checkpoint    # checkpoint | zero (untrained residual = nominal) | random (uniform actions)
progress: true        # progress bar on stderr
