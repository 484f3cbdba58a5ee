"""Stable-Baselines3's PPO as a peer learner of TorchRL's (train.learner=sb3), on the same task and settings.

vec_env.py   an SB3 VecEnv over one InsertionTask of train.num_envs scenes (one scene pool)
policy.py    SB3's ActorCriticPolicy started as bookrl's actor starts, clipped or tanh-squashed (train.sb3.squash)
convert.py   SB3's networks and VecNormalize statistics <-> bookrl's checkpoint format
learner.py   the run: SB3's PPO between bookrl's curriculum, logs, checkpoints, evaluation and stop signal

Stable-Baselines3 is imported by these modules only, and they only when train.learner=sb3 runs.
"""
