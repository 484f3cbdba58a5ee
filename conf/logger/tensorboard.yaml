backend: tensorboard   # event files in RUN_DIR/tb/; view with: tensorboard --logdir outputs/runs
