"""Throughput measurements of python -m bookrl.bench.

env_throughput.py     the TorchRL env against the raw physics bound of the same scenes (bench.mode=env)
train_throughput.py   PPO batches through bookrl.training, per curriculum stage (bench.mode=train)
"""
