"""One insertion scene in its own PyBullet DIRECT client: robot, shelf, target book.

The world is built once. An episode is reset by restoring a pristine snapshot (so nothing of the
previous episode, contact caches included, can leak into the next) and then moving bodies and
resetting joints: about 1 ms instead of ~80 ms for a rebuild. The bodies are built and moved by
robot_body (robot, gripper, servo), shelf_bodies (boards, walls, neighbours) and book_body (the
target book); this class orders their work and owns the snapshot.
"""

from __future__ import annotations

import contextlib
import os
import sys

import numpy as np
import pybullet as p
from pybullet_utils import bullet_client

from bookrl.control.release import GRIP_HOLD
from bookrl.errors import BookRLError
from bookrl.robot import RobotSpec
from bookrl.scenario import NUM_NEIGHBOURS
from bookrl.sim import camera
from bookrl.sim.book_body import grasp_finger_q, make_book
from bookrl.sim.contacts import BookContactProbe
from bookrl.sim.robot_body import RobotBody
from bookrl.sim.setup import SceneSetup, settle_substeps
from bookrl.sim.shelf_bodies import ShelfBodies
from bookrl.sim.state import StateLayout

# Dynamic neighbours are new bodies every episode. Removing and adding bodies leaves state in the client that
# restoreState does not undo, and an episode then depended on the episodes before it in its scene (measured:
# row 243 of deploy_xarm7_3mm, the shipped deployment policy, seated in a fresh scene and lost after rows 59,
# 126, 198, as in a 64-scene evaluation; experiments/deployment/results/stuck_release.md). PyBullet also never frees a
# collision shape once a body used it (~0.1 MB per reset). So the client is rebuilt from scratch after this many
# resets: every one (~25 ms per build; +10 % end to end on a 48-episode nominal evaluation, docs/performance.md).
DYNAMIC_REBUILD_EVERY_RESETS = 1
GRAVITY_MPS2 = 9.81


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


def _connect(env_cfg: dict):
    """A DIRECT client with the physics engine settings of env (rates, solver, contact)."""
    with _quiet_fds():  # PyBullet prints "argv[0]=" on every DIRECT connect
        c = bullet_client.BulletClient(connection_mode=p.DIRECT)
    contact = env_cfg["contact"]
    c.setPhysicsEngineParameter(
        fixedTimeStep=1.0 / env_cfg["physics_hz"],
        numSolverIterations=int(env_cfg["solver_iterations"]),
        erp=float(contact["erp"]),
        contactERP=float(contact["contact_erp"]),
        solverResidualThreshold=float(contact["solver_residual_threshold"]),
        deterministicOverlappingPairs=1,
    )
    if contact["box_contacts"] == "sat_hull":  # hull-hull pairs: separating-axis test, then face clipping
        c.setPhysicsEngineParameter(enableSAT=1)
    if contact["engine"]:  # any other setPhysicsEngineParameter keyword (contactSlop, splitImpulse..., see conf)
        for k, v in dict(contact["engine"]).items():  # one by one, so that a refusal names its key
            try:
                c.setPhysicsEngineParameter(**{str(k): v})
            except TypeError as err:  # an unknown keyword, or a value of the wrong type
                c.disconnect()
                raise BookRLError(
                    f"env.contact.engine.{k}={v} not allowed; PyBullet's setPhysicsEngineParameter says: {err}"
                ) from None
    c.setGravity(0, 0, -GRAVITY_MPS2)
    return c


class BookScene:
    def __init__(self, robot: RobotSpec, env_cfg: dict):
        self.robot = robot
        self.cfg = env_cfg
        self.dof = robot.dof
        self.layout = StateLayout(self.dof)
        self.dynamic_neighbours = env_cfg["neighbours"] == "dynamic"
        self.measure_contacts = bool(env_cfg["contact"]["metrics"])
        # The grasp settles before the episode starts (env.grasp.settle_s): physics substeps of the hold.
        self.settle_substeps = settle_substeps(env_cfg)
        self._build()

    def _build(self):
        self.c = _connect(self.cfg)
        self.robot_body = RobotBody(self.c, self.robot, self.cfg)
        self.shelf = ShelfBodies(self.c, self.cfg, NUM_NEIGHBOURS)
        # The robot base stands on the floor's top (z = 0), its bounding box reaching 3-4 mm below it: no contact, as
        # Bullet never pairs two fixed bodies (both in its static filter group); the moving links stay > 0.1 m above
        # the floor in the task's workspace (tested). No setCollisionFilterPair(floor, robot): with that one call the
        # golden outcomes changed (measured), although the rule names only that pair.
        self.book = None
        self.book_size = None
        self.pristine = None
        self.resets_since_build = 0
        book = self.cfg["book"]
        self._make_book(np.array([book["depth_m"], book["thickness_m"], book["height_m"]]))

    def _make_book(self, size):
        """A book of this size in place of the old one, and a new pristine snapshot (bodies far apart, no
        contacts) that every reset starts from; the old snapshot is freed (snapshots live in the client)."""
        c = self.c
        if self.book is not None:
            c.removeBody(self.book)
        self.book = make_book(c, size, self.cfg)
        self.book_size = np.array(size, dtype=np.float64)
        self.probe = BookContactProbe(c, self.book, self.robot_body.body) if self.measure_contacts else None
        self.robot_body.reset_joints(self.robot.ready_q, 0.0)
        c.performCollisionDetection()
        if self.pristine is not None:
            c.removeState(self.pristine)
        self.pristine = c.saveState()

    # ---------------------------------------------------------------- reset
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
        self.restore(setup.book_size_m)  # robot and book only: the search touches nothing else
        self.robot_body.reset_joints(setup.q0, 0.5 * self.robot.finger_max_m)
        touch = grasp_finger_q(self.c, self.robot_body, self.book, setup.book_pos_m, setup.book_quat)
        self._place(setup, finger_q=touch)
        if self.settle_substeps:
            # The episode starts with the book grasped and at rest in the hand, as the hardware's does: the arm
            # holds the start joints while the fingers squeeze, and the book settles (sags about the finger axis).
            self.step(setup.q0, GRIP_HOLD, self.settle_substeps)
        self._mark_start()  # after the settle, if any: displacement and contact maxima count from here
        return touch

    def restore(self, book_size):
        """Back to the pristine snapshot (with a book of this size), dynamic neighbours removed."""
        self.shelf.remove_dynamic()
        self.c.restoreState(self.pristine)
        if not np.allclose(book_size, self.book_size):
            # From the restored (clean) world, so the new snapshot is as clean as the first one: made
            # after an episode instead, it kept that episode's state and outcomes depended on history.
            self._make_book(book_size)

    def _place(self, setup: SceneSetup, finger_q):
        c = self.c
        self.restore(setup.book_size_m)
        c.changeDynamics(self.book, -1, mass=float(setup.book_mass_kg), lateralFriction=float(setup.book_friction))
        self.shelf.place_neighbours(setup.neighbours)
        self.shelf.place_walls(setup.wall_faces_y_m)
        self.robot_body.reset_joints(setup.q0, finger_q)
        c.resetBasePositionAndOrientation(self.book, list(setup.book_pos_m), list(setup.book_quat))
        c.resetBaseVelocity(self.book, [0, 0, 0], [0, 0, 0])
        self.robot_body.hold()

    def _mark_start(self):
        """The episode's references: neighbour start poses (displacement) and the contact probe."""
        self.shelf.mark_start()
        if self.probe is not None:
            self.probe.reset()

    # ---------------------------------------------------------------- step
    def step(self, q_target, grip_mode: int, n_substeps: int, tau_max=None):
        c, probe = self.c, self.probe
        body = self.robot_body
        torques = body.command(q_target, grip_mode, tau_max)
        for k in range(n_substeps):
            body.servo_substep(k, n_substeps)
            body.apply(torques)
            c.stepSimulation()
            if probe is not None:
                probe.sample()

    def read(self, out: np.ndarray):
        L = self.layout
        self.robot_body.read(out[L.q], out[L.fingers])
        pos, quat = self.c.getBasePositionAndOrientation(self.book)
        out[L.book_pos] = pos
        out[L.book_quat] = quat
        if self.probe is not None:
            self.probe.write(out[L.contact])
        if self.shelf.dynamic:
            self.shelf.measure(out[L.neigh])

    def raw_step(self, n_substeps: int):
        """Physics alone (the benchmark's raw bound): stepSimulation of this scene as it stands, with
        the grasp force applied as in step() (it is part of the physical system, not of control)."""
        for _ in range(n_substeps):
            self.robot_body.squeeze()
            self.c.stepSimulation()

    def render(self, **kwargs) -> np.ndarray:
        """Camera image of this scene (bookrl.sim.camera.render's keywords)."""
        return camera.render(self.c, self.cfg["shelf"], **kwargs)

    def close(self):
        try:
            self.c.disconnect()
        except Exception:  # already gone
            pass
