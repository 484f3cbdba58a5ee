"""One insertion scene in its own PyBullet DIRECT client: robot, shelf, target book.

The world is built once. An episode is reset by restoring a pristine snapshot (so nothing of the
previous episode, contact caches included, can leak into the next) and then moving bodies and
resetting joints: about 1 ms instead of ~80 ms for a rebuild.
"""
from __future__ import annotations

import contextlib
import os
import sys

import numpy as np
import pybullet as p
from pybullet_utils import bullet_client

from bookrl.control.release import GRIP_HOLD, GRIP_OPEN
from bookrl.errors import require
from bookrl.robot import RobotSpec, collision_only_urdf
from bookrl.sim.contacts import BookContactProbe
from bookrl.sim.setup import SceneSetup

# Largest neighbour box; smaller books are represented by moving it (see place_neighbours).
NEIGH_BOX_THICKNESS_M = 0.040
NEIGH_BOX_HEIGHT_M = 0.300
FAR_AWAY = (5.0, 5.0, -5.0)
DYNAMIC_REAR_GAP_M = 0.001   # dynamic neighbours: rear face this far off the back board (no initial contact)
GRASP_BISECTION_STEPS = 18   # touching finger position: per-finger stroke / 2^18, about 0.16 um
# Dynamic neighbours are new bodies every episode, and PyBullet never frees a collision shape once a
# body used it (~0.1 MB per reset, measured): the client is rebuilt from scratch after this many resets.
DYNAMIC_REBUILD_EVERY_RESETS = 200


@contextlib.contextmanager
def _quiet_fds():
    """Silence C-level stdout while PyBullet connects (it writes straight to file descriptor 1)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def state_size(dof: int) -> int:
    """Per-scene state vector: q (dof), fingers (2), book pos (3), quat (4), neighbour displacement (1),
    book contact maxima since reset (3: lateral overlap m, vertical overlap m, shelf force N)."""
    return dof + 2 + 3 + 4 + 1 + 3


def _fields(neigh):
    """Per neighbour (x_front_m, y_face_m, side, thickness_m, height_m, z_bottom_m), read by name."""
    names = ("x_front_m", "y_face_m", "side", "thickness_m", "height_m", "z_bottom_m")
    return zip(*(neigh[name] for name in names))


class StateLayout:
    def __init__(self, dof: int):
        self.q = slice(0, dof)
        self.fingers = slice(dof, dof + 2)
        self.book_pos = slice(dof + 2, dof + 5)
        self.book_quat = slice(dof + 5, dof + 9)
        self.neigh_disp = dof + 9   # largest neighbour displacement since reset (dynamic mode), m
        self.contact = slice(dof + 10, dof + 13)   # BookContactProbe maxima since reset (zeros if not measured)
        self.size = state_size(dof)


class BookScene:
    def __init__(self, robot: RobotSpec, env_cfg: dict):
        self.robot = robot
        self.cfg = env_cfg
        self.dof = robot.dof
        self.layout = StateLayout(self.dof)
        self.dynamic_neighbours = env_cfg["neighbours"] == "dynamic"
        self.measure_contacts = bool(env_cfg["contact"]["metrics"])
        self._build()

    def _build(self):
        env_cfg = self.cfg
        with _quiet_fds():   # PyBullet prints "argv[0]=" on every DIRECT connect
            c = bullet_client.BulletClient(connection_mode=p.DIRECT)
        self.c = c
        contact = env_cfg["contact"]
        c.setPhysicsEngineParameter(fixedTimeStep=1.0 / env_cfg["physics_hz"],
                                    numSolverIterations=int(env_cfg["solver_iterations"]),
                                    erp=float(contact["erp"]), contactERP=float(contact["contact_erp"]),
                                    solverResidualThreshold=float(contact["solver_residual_threshold"]),
                                    deterministicOverlappingPairs=1)
        if contact["engine"]:   # any other setPhysicsEngineParameter keyword (contactSlop, splitImpulse..., see conf)
            c.setPhysicsEngineParameter(**{str(k): v for k, v in dict(contact["engine"]).items()})
        c.setGravity(0, 0, -9.81)
        self._load_robot()
        self._build_shelf()
        self.book = None
        self.book_size = None
        self.neighbours_dyn: list[int] = []
        self.pristine = None
        self.resets_since_build = 0
        self._make_book(np.array([env_cfg["book"]["depth_m"], env_cfg["book"]["thickness_m"],
                                  env_cfg["book"]["height_m"]]))

    # ---------------------------------------------------------------- build
    def _load_robot(self):
        c, r = self.c, self.robot
        urdf = r.urdf_path if self.cfg.get("visuals", False) else collision_only_urdf(r.urdf_path)
        self.body = c.loadURDF(urdf, basePosition=r.base_position, useFixedBase=True)
        names, links = {}, {}
        for j in range(c.getNumJoints(self.body)):
            info = c.getJointInfo(self.body, j)
            names[info[1].decode()] = j
            links[info[12].decode()] = j
        self.arm_idx = [names[n] for n in r.arm_joints]
        self.finger_idx = [names[n] for n in r.finger_joints]
        self.tcp_idx = links[r.tcp_link]
        grasp = self.cfg["grasp"]
        for j in self.finger_idx:
            c.changeDynamics(self.body, j, lateralFriction=grasp["finger_lateral_friction"],
                             spinningFriction=grasp["finger_spinning_friction"])
            if grasp["pad_stiffness"] is not None:   # the pybullet_data Panda URDF: 30000 N/m, 1000 N s/m
                c.changeDynamics(self.body, j, contactStiffness=float(grasp["pad_stiffness"]),
                                 contactDamping=float(grasp["pad_damping"]))
        # Couple the fingers (ratio -1 between the two prismatic joints): without it a side push
        # drives the finger pair to one limit and leaves the book off-centre. The Panda's spindle
        # drive is not back-drivable, so the coupling is stiff (a weak one let a 50 N side load walk
        # the book 30 mm along the finger axis).
        gear = c.createConstraint(self.body, self.finger_idx[0], self.body, self.finger_idx[1],
                                  jointType=p.JOINT_GEAR, jointAxis=[1, 0, 0],
                                  parentFramePosition=[0, 0, 0], childFramePosition=[0, 0, 0])
        c.changeConstraint(gear, gearRatio=-1, erp=float(grasp["finger_coupling_erp"]),
                           maxForce=float(grasp["finger_coupling_max_force_n"]))
        self.all_joint_idx = self.arm_idx + self.finger_idx
        self.grip_mode = -1
        self._arm_forces = list(r.joint_max_force)
        # Gravity compensation (env.control.drive): joint torques for the arm's weight, from PyBullet's
        # inverse dynamics once per control step, added to the position servo (which then only has to
        # supply the task force, capped per step by InsertionTask when a wrench limit is set).
        self.gravity_comp = bool(self.cfg["control"]["drive"]["gravity_compensation"])
        movable = [j for j in range(c.getNumJoints(self.body)) if c.getJointInfo(self.body, j)[2] != p.JOINT_FIXED]
        # Inverse dynamics takes every movable joint in index order: for both robots that is exactly the arm
        # joints then the fingers, the order read() reads them in, so its joint positions serve as they are.
        require(not self.gravity_comp or movable == self.all_joint_idx,
                f"env.control.drive.gravity_compensation with robot '{r.name}': movable joints {movable} are not "
                f"the arm joints then the fingers {self.all_joint_idx}")
        self._q_dof = None
        self._arm_gains = [float(self.cfg["control"]["position_gain"])] * self.dof
        self._squeeze = [-r.finger_force_n, -r.finger_force_n]

    def _body(self, mass, col, vis, pos):
        # Static shelf bodies as maximal-coordinate (rigid) bodies: the same contacts and bit-identical
        # trajectories (tested), but stepSimulation skips them in the multibody pipeline (~9 % less CPU
        # per step, measured; docs/contact_fidelity.md). env.contact.static_maximal=false: as before.
        maximal = mass == 0.0 and bool(self.cfg["contact"]["static_maximal"])
        return self.c.createMultiBody(mass, col, vis, basePosition=list(pos), useMaximalCoordinates=maximal)

    def _box(self, half, pos, mass=0.0, rgba=(0.6, 0.45, 0.3, 1.0), friction=None):
        c = self.c
        col = c.createCollisionShape(p.GEOM_BOX, halfExtents=list(half))
        vis = c.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba))
        b = self._body(mass, col, vis, pos)
        c.changeDynamics(b, -1, lateralFriction=friction if friction is not None else self.cfg["shelf"]["lateral_friction"])
        return b

    def _neighbour(self, half, side, pos, mass=0.0, rgba=(0.25, 0.35, 0.5, 1.0), visual=True):
        """A neighbour book: a box whose slot-side front edge (its spine edge) is rounded with radius r.

        side = -1: the slot lies at +y of this book; +1: at -y. Local x points into the shelf, so the
        front (mouth) face is at -hx. Compound of two boxes and a cylinder, all exact primitives.
        visual=False: no visual shape (dynamic neighbours are made anew every reset and PyBullet
        frees no shape; only rendering needs them).
        """
        c = self.c
        hx, hy, hz = half
        r = float(self.cfg["shelf"]["spine_radius_m"])
        if r == 0.0:   # square spine (env.shelf.spine_radius_m=0): one exact box
            col = c.createCollisionShape(p.GEOM_BOX, halfExtents=list(half))
            vis = c.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba)) if visual else -1
            b = self._body(mass, col, vis, pos)
            c.changeDynamics(b, -1, lateralFriction=self.cfg["shelf"]["lateral_friction"])
            return b
        shapes = dict(
            shapeTypes=[p.GEOM_BOX, p.GEOM_BOX, p.GEOM_CYLINDER],
            halfExtents=[[hx - r / 2, hy, hz], [r / 2, hy - r / 2, hz], [0, 0, 0]],
            radii=[0, 0, r], lengths=[0, 0, 2 * hz],
            collisionFramePositions=[[r / 2, 0, 0], [-hx + r / 2, side * r / 2, 0], [-hx + r, -side * (hy - r), 0]],
        )
        col = c.createCollisionShapeArray(**shapes)
        vis = -1 if not visual else c.createVisualShapeArray(shapeTypes=shapes["shapeTypes"], halfExtents=shapes["halfExtents"],
                                       radii=shapes["radii"], lengths=shapes["lengths"],
                                       visualFramePositions=shapes["collisionFramePositions"],
                                       rgbaColors=[list(rgba)] * 3)
        b = self._body(mass, col, vis, pos)
        c.changeDynamics(b, -1, lateralFriction=self.cfg["shelf"]["lateral_friction"])
        return b

    def _build_shelf(self):
        sh = self.cfg["shelf"]
        mouth, top, depth = sh["mouth_x_m"], sh["board_top_z_m"], sh["slot_depth_m"]
        wood = (0.55, 0.38, 0.22, 1.0)
        half_w, base_t, back_t = sh["board_width_m"] / 2, sh["base_board_thickness_m"] / 2, sh["back_board_thickness_m"] / 2
        back_h = sh["back_board_height_m"] / 2
        self.base_board = self._box((depth / 2 + sh["base_board_overhang_m"], half_w, base_t), (mouth + depth / 2, 0, top - base_t),
                                    rgba=wood)
        self.back_board = self._box((back_t, half_w, back_h), (mouth + depth + back_t, 0, top + back_h), rgba=wood)
        self.walls = [self._box((depth / 2, sh["wall_thickness_m"] / 2, sh["wall_height_m"] / 2), FAR_AWAY, rgba=wood)
                      for _ in range(2)]
        if not self.dynamic_neighbours:
            half = (depth / 2, NEIGH_BOX_THICKNESS_M / 2, NEIGH_BOX_HEIGHT_M / 2)
            colours = [(0.2 + 0.06 * (j % 5), 0.3, 0.5 - 0.04 * (j % 4), 1.0) for j in range(11)]
            # One pool per side of the slot (the rounded spine edge faces the slot); unused ones stay far away.
            self.neighbours = {side: [self._neighbour(half, side, FAR_AWAY, rgba=colours[j]) for j in range(11)]
                               for side in (-1.0, 1.0)}

    def _make_book(self, size):
        c = self.c
        if self.book is not None:
            c.removeBody(self.book)
        half = [size[0] / 2, size[1] / 2, size[2] / 2]
        contact = self.cfg["contact"]
        book = self.cfg["book"]
        if contact["book_shape"] == "hull":
            # A convex hull of the box shrunk by the margin, with that margin: the same faces, edges
            # rounded by the margin, and GJK contacts that exist before touching (the box-box detector
            # makes none until the boxes penetrate).
            m = float(contact["book_margin_m"])
            inner = np.asarray(half) - m
            verts = [list(inner * np.array(corner)) for corner in np.ndindex(2, 2, 2) for corner in [np.array(corner) * 2 - 1]]
            col = c.createCollisionShape(p.GEOM_MESH, vertices=verts)
            vis = c.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.75, 0.12, 0.1, 1.0])
            self.book = self._body(book["mass_kg"], col, vis, FAR_AWAY)
            c.changeDynamics(self.book, -1, lateralFriction=book["lateral_friction"], collisionMargin=m)
        else:
            self.book = self._box(half, FAR_AWAY, mass=book["mass_kg"], rgba=(0.75, 0.12, 0.1, 1.0),
                                  friction=book["lateral_friction"])
        if contact["book_stiffness"] is not None:   # per-body contact spring: erp = dt k / (dt k + d), cfm = 1 / (dt k + d)
            c.changeDynamics(self.book, -1, contactStiffness=float(contact["book_stiffness"]),
                             contactDamping=float(contact["book_damping"]))
        self.book_size = np.array(size, dtype=np.float64)
        self.probe = BookContactProbe(c, self.book, self.body) if self.measure_contacts else None
        self._reset_robot(self.robot.ready_q, 0.0)
        self.c.performCollisionDetection()
        # The pristine snapshot every reset starts from (bodies far apart, no contacts); a new book
        # (env.book.randomize) replaces it, and the old one is freed (snapshots live in the client).
        if self.pristine is not None:
            c.removeState(self.pristine)
        self.pristine = c.saveState()

    # ---------------------------------------------------------------- reset
    def _reset_robot(self, q, finger_q):
        c = self.c
        for j, v in zip(self.arm_idx, q):
            c.resetJointState(self.body, j, float(v), 0.0)
        for j in self.finger_idx:
            c.resetJointState(self.body, j, float(finger_q), 0.0)

    def grasp_finger_q(self, book_pos, book_quat) -> float:
        """Finger position at which the pads just touch the book (bisection on the contact distance)."""
        c = self.c
        c.resetBasePositionAndOrientation(self.book, book_pos, book_quat)
        lo, hi = 0.0, self.robot.finger_max_m
        for _ in range(GRASP_BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            for j in self.finger_idx:
                c.resetJointState(self.body, j, mid, 0.0)
            c.performCollisionDetection()
            touching = any(c.getClosestPoints(self.body, self.book, 0.0, linkIndexA=j) for j in self.finger_idx)
            lo, hi = (mid, hi) if touching else (lo, mid)
        return hi

    def reset(self, setup: SceneSetup) -> float:
        """Place everything for a new episode, fingers just touching the book; returns that finger position.

        All geometry is computed by the caller (task code). The pristine snapshot is restored twice:
        first with only the robot and the book placed, to find the touching finger position, then again
        before everything is placed, so the collision queries of that search leave nothing behind
        (outcomes must not depend on what ran before).
        """
        if self.dynamic_neighbours and self.resets_since_build >= DYNAMIC_REBUILD_EVERY_RESETS:
            self.close()
            self._build()
        self.resets_since_build += 1
        self._restore(setup.book_size_m)   # robot and book only: the search touches nothing else
        self._reset_robot(setup.q0, 0.5 * self.robot.finger_max_m)
        touch = self.grasp_finger_q(setup.book_pos_m, setup.book_quat)
        self._place(setup, finger_q=touch)
        return touch

    def _restore(self, book_size):
        """Back to the pristine snapshot (with a book of this size), dynamic neighbours removed."""
        c = self.c
        for b in self.neighbours_dyn:   # dynamic neighbours are not part of the pristine snapshot
            c.removeBody(b)
        self.neighbours_dyn = []
        c.restoreState(self.pristine)
        if not np.allclose(book_size, self.book_size):
            # From the restored (clean) world, so the new snapshot is as clean as the first one: made
            # after an episode instead, it kept that episode's state and outcomes depended on history.
            self._make_book(book_size)

    def _place(self, setup: SceneSetup, finger_q):
        c = self.c
        self._restore(setup.book_size_m)
        c.changeDynamics(self.book, -1, mass=float(setup.book_mass_kg), lateralFriction=float(setup.book_friction))
        self._place_neighbours(setup.neighbours)
        sh = self.cfg["shelf"]
        x = sh["mouth_x_m"] + sh["slot_depth_m"] / 2
        # walls_y are the walls' inner faces (bookrl.shelf.shelf_layout): centre the 20 mm wall boxes outside
        # them (centred on the face, a wall would start 8 mm inside a movable end book and shove it).
        half_t = sh["wall_thickness_m"] / 2
        walls_y = (float(setup.wall_faces_y_m[0]) - half_t, float(setup.wall_faces_y_m[1]) + half_t)
        for w, y in zip(self.walls, walls_y):
            c.resetBasePositionAndOrientation(w, (x, float(y), sh["board_top_z_m"] + sh["wall_height_m"] / 2), (0, 0, 0, 1))
        self._reset_robot(setup.q0, finger_q)
        self._q_dof = None
        c.resetBasePositionAndOrientation(self.book, list(setup.book_pos_m), list(setup.book_quat))
        c.resetBaseVelocity(self.book, [0, 0, 0], [0, 0, 0])
        self._hold()
        self.neigh_start = [c.getBasePositionAndOrientation(b)[0] for b in self.neighbours_dyn]
        if self.probe is not None:
            self.probe.reset()

    def _place_neighbours(self, neigh):
        """neigh: (11,) bookrl.shelf.NEIGHBOUR_DTYPE records (front face x, slot-side face y, side, size)."""
        c = self.c
        if self.dynamic_neighbours:
            sh = self.cfg["shelf"]
            back = sh["mouth_x_m"] + sh["slot_depth_m"]
            for x_front, y_face, side, t, h, z0 in _fields(neigh):
                # Front face at x_front (recessed up to 15 mm), rear face 1 mm off the back board: no initial contact.
                half = ((back - x_front) / 2 - DYNAMIC_REAR_GAP_M / 2, t / 2, h / 2)
                pos = (x_front + half[0], y_face + side * t / 2, z0 + h / 2)
                self.neighbours_dyn.append(self._neighbour(half, side, pos, mass=self.cfg["shelf"]["neighbour_mass_kg"],
                                                           visual=self.cfg.get("visuals", False)))
            return
        # Static: a fixed-size box whose slot-side face and front face sit exactly where the book's
        # would; the unused thickness extends away from the slot (into the next static book) and the
        # unused height sinks into the base board. Static-static overlap costs nothing in Bullet.
        depth = self.cfg["shelf"]["slot_depth_m"]
        used = {-1.0: 0, 1.0: 0}
        for x_front, y_face, side, t, h, z0 in _fields(neigh):
            b = self.neighbours[side][used[side]]
            used[side] += 1
            pos = (x_front + depth / 2, y_face + side * NEIGH_BOX_THICKNESS_M / 2, z0 + h - NEIGH_BOX_HEIGHT_M / 2)
            c.resetBasePositionAndOrientation(b, pos, (0, 0, 0, 1))

    # ---------------------------------------------------------------- step
    def _hold(self):
        """Friction grasp: default finger motors off, then a constant closing force on each finger.

        The force (TORQUE_CONTROL) lasts one stepSimulation, so step() re-sends it every substep.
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
            self._hold()
            return
        r = self.robot
        target = r.finger_max_m if mode == GRIP_OPEN else 0.0
        gain = float(self.cfg["grasp"]["finger_position_gain"])
        self.c.setJointMotorControlArray(self.body, self.finger_idx, p.POSITION_CONTROL,
                                         targetPositions=[target, target],
                                         forces=[r.finger_force_n] * 2, positionGains=[gain, gain])
        self.grip_mode = mode

    def step(self, q_target, grip_mode: int, n_substeps: int, tau_max=None):
        c = self.c
        forces = self._arm_forces if tau_max is None else list(np.minimum(tau_max, self._arm_forces))
        c.setJointMotorControlArray(self.body, self.arm_idx, p.POSITION_CONTROL, targetPositions=q_target,
                                    forces=forces, positionGains=self._arm_gains)
        self.set_gripper(grip_mode)
        hold, probe = self.grip_mode == GRIP_HOLD, self.probe
        idx, torque = (self.finger_idx, self._squeeze) if hold else (None, None)
        if self.gravity_comp:
            if self._q_dof is None:
                self._q_dof = [s[0] for s in c.getJointStates(self.body, self.all_joint_idx)]
            zeros = [0.0] * len(self._q_dof)
            g_arm = list(c.calculateInverseDynamics(self.body, self._q_dof, zeros, zeros)[: self.dof])
            idx, torque = (self.arm_idx + self.finger_idx, g_arm + self._squeeze) if hold else (self.arm_idx, g_arm)
        for _ in range(n_substeps):
            if idx is not None:
                c.setJointMotorControlArray(self.body, idx, p.TORQUE_CONTROL, forces=torque)
            c.stepSimulation()
            if probe is not None:
                probe.sample()

    def read(self, out: np.ndarray):
        c, L = self.c, self.layout
        js = c.getJointStates(self.body, self.all_joint_idx)
        out[L.q] = [s[0] for s in js[: self.dof]]
        if self.gravity_comp:
            self._q_dof = [s[0] for s in js]
        out[L.fingers] = [s[0] for s in js[self.dof:]]
        pos, quat = c.getBasePositionAndOrientation(self.book)
        out[L.book_pos] = pos
        out[L.book_quat] = quat
        if self.probe is not None:
            self.probe.write(out[L.contact])
        if self.neighbours_dyn:
            disp = 0.0
            for b, start in zip(self.neighbours_dyn, self.neigh_start):
                now = c.getBasePositionAndOrientation(b)[0]
                disp = max(disp, float(np.linalg.norm(np.subtract(now, start))))
            out[L.neigh_disp] = disp

    def raw_step(self, n_substeps: int):
        """Physics alone (the benchmark's raw bound): stepSimulation of this scene as it stands, with
        the grasp force applied as in step() (it is part of the physical system, not of control)."""
        c = self.c
        for _ in range(n_substeps):
            if self.grip_mode == GRIP_HOLD:
                c.setJointMotorControlArray(self.body, self.finger_idx, p.TORQUE_CONTROL, forces=self._squeeze)
            c.stepSimulation()

    # ---------------------------------------------------------------- camera
    def render(self, width=320, height=240, target=None, distance=0.75, yaw=-60.0, pitch=-25.0):
        c = self.c
        sh = self.cfg["shelf"]
        if target is None:
            target = (sh["mouth_x_m"] - 0.02, 0.0, sh["board_top_z_m"] + 0.12)
        view = c.computeViewMatrixFromYawPitchRoll(target, distance, yaw, pitch, 0.0, 2)
        proj = c.computeProjectionMatrixFOV(50.0, width / height, 0.02, 5.0)
        img = c.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER)
        rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (height, width, 4))
        return rgba[:, :, :3].copy()

    def close(self):
        try:
            self.c.disconnect()
        except Exception:  # already gone
            pass
