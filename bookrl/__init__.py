"""bookrl: hybrid residual RL for contact-rich robotic book insertion (PyBullet + TorchRL).

Data flow, one module per step:
scenario (sampled / frozen bank) -> sim.scene (one PyBullet client per scene) -> task.slot_frame
(task state in the slot frame) -> control.nominal + control.fusion -> kinematics (batched IK)
-> physics -> task.observation / task.reward / task.success -> env (TorchRL) -> train / evaluate.
"""

__version__ = "0.1.0"

GYM_ID = "bookrl/BookInsertion-v0"

try:  # gymnasium is optional at import time: without it `import bookrl` still works (no gym id registered)
    import gymnasium as _gymnasium
except ImportError:  # pragma: no cover
    _gymnasium = None
if _gymnasium is not None and GYM_ID not in _gymnasium.registry:  # the env module (PyBullet, torch) loads at make
    _gymnasium.register(
        id=GYM_ID,
        entry_point="bookrl.gym_env:BookInsertionGymEnv",
        vector_entry_point="bookrl.gym_env:BookInsertionVectorEnv",
    )
