"""bookrl: hybrid residual RL for contact-rich robotic book insertion (PyBullet + TorchRL).

Data flow, one module per step:
scenario (sampled / frozen bank) -> sim.scene (one PyBullet client per scene) -> task.slot_frame
(task state in the slot frame) -> control.nominal + control.fusion -> kinematics (batched IK)
-> physics -> task.observation / task.reward / task.success -> env (TorchRL) -> train / evaluate.
"""

__version__ = "0.1.0"
