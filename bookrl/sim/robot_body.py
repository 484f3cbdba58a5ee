"""The robot in one PyBullet client: URDF, joint indices, coupled fingers, gripper modes, the arm servo.

The arm is a position servo (POSITION_CONTROL at the vendor torque limits, or per-step caps), with
optional gravity compensation torques. Its target either jumps to the new control step's joints at the step
(the paper's simulation) or ramps to them over the step's physics substeps (env.control.drive.substep_ramp).
The grasp is a constant closing force on both fingers (GRIP_HOLD), re-sent before every physics substep;
opening and closing are position moves.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from bookrl.control.release import GRIP_HOLD, GRIP_OPEN
from bookrl.errors import require
from bookrl.robot import RobotSpec, collision_only_urdf


class RobotBody:
    def __init__(self, c, robot: RobotSpec, env_cfg: dict):
        self.c, self.robot, self.dof = c, robot, robot.dof
        self.grasp_cfg = env_cfg["grasp"]
        urdf = robot.urdf_path if env_cfg.get("visuals", False) else collision_only_urdf(robot.urdf_path)
        self.body = c.loadURDF(urdf, basePosition=robot.base_position, useFixedBase=True)
        names, links = {}, {}
        for j in range(c.getNumJoints(self.body)):
            info = c.getJointInfo(self.body, j)
            names[info[1].decode()] = j
            links[info[12].decode()] = j
        self.arm_idx = [names[n] for n in robot.arm_joints]
        self.finger_idx = [names[n] for n in robot.finger_joints]
        self.tcp_idx = links[robot.tcp_link]
        self._finger_pads()
        self._couple_fingers()
        self.all_joint_idx = self.arm_idx + self.finger_idx
        self.grip_mode = -1
        self._arm_forces = list(robot.joint_max_force)
        # Gravity compensation (env.control.drive): joint torques for the arm's weight, from PyBullet's
        # inverse dynamics once per control step, added to the position servo (which then only has to
        # supply the task force, capped per step by InsertionTask when a wrench limit is set).
        self.gravity_comp = bool(env_cfg["control"]["drive"]["gravity_compensation"])
        movable = [j for j in range(c.getNumJoints(self.body)) if c.getJointInfo(self.body, j)[2] != p.JOINT_FIXED]
        # Inverse dynamics takes every movable joint in index order: for both robots that is exactly the arm
        # joints then the fingers, the order read() reads them in, so its joint positions serve as they are.
        require(
            not self.gravity_comp or movable == self.all_joint_idx,
            f"env.control.drive.gravity_compensation with robot '{robot.name}': movable joints {movable} are not "
            f"the arm joints then the fingers {self.all_joint_idx}",
        )
        self._q_dof = None  # joint positions of the last read (gravity compensation), None = read them
        self._arm_gains = [float(env_cfg["control"]["position_gain"])] * self.dof
        # env.control.drive.substep_ramp: the servo target moves linearly from the last step's target to the new one
        # over the substeps (the hardware's Servo/velocity layer executes a 20 Hz target as motion over the 50 ms)
        self.ramp = bool(env_cfg["control"]["drive"]["substep_ramp"])
        self._q_last = None  # the servo's last target (ramp start); the joints at the last reset
        self._ramp = None  # (from, to, forces) of the step under way
        self._squeeze = [-robot.finger_force_n, -robot.finger_force_n]

    def _finger_pads(self):
        grasp = self.grasp_cfg
        for j in self.finger_idx:
            self.c.changeDynamics(
                self.body, j, lateralFriction=grasp["finger_lateral_friction"], spinningFriction=grasp["finger_spinning_friction"]
            )
            if grasp["pad_stiffness"] is not None:  # the pybullet_data Panda URDF: 30000 N/m, 1000 N s/m
                self.c.changeDynamics(
                    self.body, j, contactStiffness=float(grasp["pad_stiffness"]), contactDamping=float(grasp["pad_damping"])
                )

    def _couple_fingers(self):
        """Gear coupling, ratio -1 between the two prismatic finger joints.

        Without it a side push drives the finger pair to one limit and leaves the book off-centre. The
        Panda's spindle drive is not back-drivable, so the coupling is stiff (a weak one let a 50 N side
        load walk the book 30 mm along the finger axis).
        """
        c, grasp = self.c, self.grasp_cfg
        gear = c.createConstraint(
            self.body,
            self.finger_idx[0],
            self.body,
            self.finger_idx[1],
            jointType=p.JOINT_GEAR,
            jointAxis=[1, 0, 0],
            parentFramePosition=[0, 0, 0],
            childFramePosition=[0, 0, 0],
        )
        c.changeConstraint(
            gear, gearRatio=-1, erp=float(grasp["finger_coupling_erp"]), maxForce=float(grasp["finger_coupling_max_force_n"])
        )

    # ---------------------------------------------------------------- joints
    def reset_joints(self, q, finger_q):
        """Arm at q, both fingers at finger_q (m), all at rest; the servo forgets its last reading."""
        for j, v in zip(self.arm_idx, q):
            self.c.resetJointState(self.body, j, float(v), 0.0)
        self.set_fingers(finger_q)
        self._q_dof = None
        self._q_last = np.array(q, dtype=np.float64)  # at rest: the servo holds where the arm is

    def set_fingers(self, finger_q):
        for j in self.finger_idx:
            self.c.resetJointState(self.body, j, float(finger_q), 0.0)

    def read(self, out_q: np.ndarray, out_fingers: np.ndarray):
        js = self.c.getJointStates(self.body, self.all_joint_idx)
        out_q[:] = [s[0] for s in js[: self.dof]]
        if self.gravity_comp:
            self._q_dof = [s[0] for s in js]
        out_fingers[:] = [s[0] for s in js[self.dof :]]

    # ---------------------------------------------------------------- gripper
    def hold(self):
        """Friction grasp: default finger motors off, then a constant closing force on each finger.

        The force (TORQUE_CONTROL) lasts one stepSimulation, so it is re-sent every substep (torques).
        The book slips and turns whenever contact loads exceed what friction at that squeeze holds.
        (A force-capped velocity motor instead of the torque fought the gear coupling: measured 4.6 mm
        finger asymmetry and a 47 mm drop in 3 s of free holding.)
        """
        self.c.setJointMotorControlArray(self.body, self.finger_idx, p.VELOCITY_CONTROL, forces=[0.0, 0.0])
        self.grip_mode = GRIP_HOLD

    def set_gripper(self, mode: int):
        if mode == self.grip_mode:
            return
        if mode == GRIP_HOLD:
            self.hold()
            return
        r = self.robot
        target = r.finger_max_m if mode == GRIP_OPEN else 0.0
        gain = float(self.grasp_cfg["finger_position_gain"])
        self.c.setJointMotorControlArray(
            self.body,
            self.finger_idx,
            p.POSITION_CONTROL,
            targetPositions=[target, target],
            forces=[r.finger_force_n] * 2,
            positionGains=[gain, gain],
        )
        self.grip_mode = mode

    # ---------------------------------------------------------------- control step
    def command(self, q_target, grip_mode: int, tau_max=None):
        """Servo targets and gripper mode for one control step; returns the (joints, torques) to apply
        before every substep (the squeeze while holding, gravity torques when compensated), or None."""
        c = self.c
        forces = self._arm_forces if tau_max is None else list(np.minimum(tau_max, self._arm_forces))
        if self.ramp:  # the targets are sent substep by substep (servo_substep)
            q_to = np.asarray(q_target, dtype=np.float64)
            self._ramp = (self._q_last, q_to, forces)
            self._q_last = q_to
        else:
            self._servo(q_target, forces)
        self.set_gripper(grip_mode)
        hold = self.grip_mode == GRIP_HOLD
        if not self.gravity_comp:
            return (self.finger_idx, self._squeeze) if hold else None
        if self._q_dof is None:
            self._q_dof = [s[0] for s in c.getJointStates(self.body, self.all_joint_idx)]
        zeros = [0.0] * len(self._q_dof)
        g_arm = list(c.calculateInverseDynamics(self.body, self._q_dof, zeros, zeros)[: self.dof])
        return (self.arm_idx + self.finger_idx, g_arm + self._squeeze) if hold else (self.arm_idx, g_arm)

    def _servo(self, q_target, forces):
        self.c.setJointMotorControlArray(
            self.body, self.arm_idx, p.POSITION_CONTROL, targetPositions=q_target, forces=forces, positionGains=self._arm_gains
        )

    def servo_substep(self, k: int, n: int):
        """With the ramp: the servo target of substep k (0-based) of n, k+1 n-ths of the way to the step's target."""
        if self.ramp:
            q_from, q_to, forces = self._ramp
            self._servo(list(q_from + (q_to - q_from) * ((k + 1) / n)), forces)

    def apply(self, torques):
        """Send the per-substep torques of command() (None: nothing)."""
        if torques is not None:
            self.c.setJointMotorControlArray(self.body, torques[0], p.TORQUE_CONTROL, forces=torques[1])

    def squeeze(self):
        """The grasp force alone while holding (the physics benchmark's raw step)."""
        if self.grip_mode == GRIP_HOLD:
            self.c.setJointMotorControlArray(self.body, self.finger_idx, p.TORQUE_CONTROL, forces=self._squeeze)
