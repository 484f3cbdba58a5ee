"""N scenes spread over W worker processes, behind one batched interface.

    pool = ScenePool(robot, env_cfg, N, W)             # built (~50-80 ms per scene), used, closed
    with ScenePools() as pools:                         # a protocol's runs: one pool per setting
        pool = pools.get(robot, env_cfg, N, W)           # built once, handed out again (bookrl.sim.pool_cache)

Why not TorchRL's ParallelEnv: each control step needs ONE batched IK call over all N scenes
(pytorch-kinematics costs ~1 ms per call regardless of batch size), so the batch must come back to
this process between the policy and the physics. Workers here hold PyBullet clients only; commands
go over a pipe, arrays through shared memory (no pickling on the hot path); each worker runs
bookrl.sim.worker's loop. W = 0 runs every scene in this process (tests, debugging).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
import weakref
from collections import defaultdict

import numpy as np

from bookrl.control.drive import has_torque_caps
from bookrl.errors import BookRLError
from bookrl.robot import RobotSpec
from bookrl.sim.setup import SceneSetups, setup_fields, write_setups
from bookrl.sim.state import StateLayout
from bookrl.sim.worker import SceneGroup, worker_main


# Shared arrays: name -> (per-row shape, dtype)
def _fields(dof):
    return {
        "q_cmd": ((dof,), np.float64),
        "tau_max": ((dof,), np.float64),  # per-step arm servo torque caps (N m), read when env.control.drive.wrench_limit is set
        "grip_cmd": ((), np.int64),
        "state": ((StateLayout(dof).size,), np.float64),
        "reset_mask": ((), np.bool_),
        "active": ((), np.bool_),  # scenes stepped by step(); an idle scene keeps its state (nothing left to run)
        **setup_fields(dof),  # what the masked scenes are reset to (bookrl.sim.setup.SceneSetup)
    }


def _alloc(ctx, n, fields):
    raws, arrays = {}, {}
    for name, (shape, dtype) in fields.items():
        count = int(n * np.prod(shape, dtype=np.int64))
        raw = ctx.RawArray("b", max(1, count * np.dtype(dtype).itemsize))
        raws[name] = raw
        arrays[name] = np.frombuffer(raw, dtype=dtype, count=count).reshape((n,) + shape)
    return raws, arrays


# Parent ends of every live pool's pipes in this process. A forked worker inherits copies of all of them;
# it closes them at once, so that the death of the parent is seen (EOF) by every worker of every pool.
_PARENT_ENDS: "weakref.WeakSet" = weakref.WeakSet()
CLOSE_TIMEOUT_S = 5.0


class WorkerError(BookRLError):
    """A scene worker failed or vanished (one line at the command line, like every bookrl error)."""


def _is_error(msg) -> bool:
    return isinstance(msg, tuple) and len(msg) == 2 and msg[0] == "error"


def _shutdown(conns, procs, timeout: float = CLOSE_TIMEOUT_S) -> None:
    """Close workers: ask, wait up to `timeout`, then SIGTERM, then SIGKILL. Never blocks longer."""
    for c in conns:
        try:
            c.send(("close", None))
        except (BrokenPipeError, OSError, ValueError):
            pass
    deadline = time.monotonic() + timeout
    for c in conns:
        try:
            if c.poll(max(0.0, deadline - time.monotonic())):
                c.recv()
        except (EOFError, OSError, ValueError):
            pass
    for proc in procs:
        proc.join(timeout=max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.terminate()
            proc.join(timeout=1.0)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=1.0)
    for c in conns:
        try:
            c.close()
        except OSError:
            pass


class ScenePool:
    def __init__(self, robot: RobotSpec, env_cfg: dict, num_envs: int, num_workers: int):
        self.n = int(num_envs)
        self.dof = robot.dof
        self.layout = StateLayout(self.dof)
        self.capped = has_torque_caps(env_cfg["control"]["drive"])  # step() needs the servo's caps
        fields = _fields(self.dof)
        w = min(int(num_workers), self.n)
        self.num_workers = w
        # fork: fast start and no __main__ guard needed in user scripts; workers touch only PyBullet
        # and numpy, never torch. BOOKRL_MP_START=spawn where fork is unavailable or unwanted.
        ctx = mp.get_context(os.environ.get("BOOKRL_MP_START", "fork" if os.name == "posix" else "spawn"))
        raws, self.a = _alloc(ctx, self.n, fields)
        self.a["active"][:] = True
        bounds = np.linspace(0, self.n, max(w, 1) + 1).astype(int)
        self.bounds = [(int(bounds[k]), int(bounds[k + 1])) for k in range(max(w, 1))]
        self.conns, self.procs, self.local = [], [], None
        self.busy = defaultdict(float)
        self.kept_open = False  # ScenePools: close() does nothing until the pools' block ends
        if w == 0:
            self.local = SceneGroup(robot, env_cfg, 0, self.n, self.a)
            return
        start = ctx.get_start_method()
        for lo, hi in self.bounds:
            parent, child = ctx.Pipe()
            # fork: the child closes its copies of the parent ends (its own and other pools'); spawn
            # inherits no descriptors.
            inherited = (list(_PARENT_ENDS) + self.conns + [parent]) if start == "fork" else []
            proc = ctx.Process(
                target=worker_main,
                args=(child, robot, env_cfg, self.n, lo, hi, raws, fields, os.getpid(), inherited),
                daemon=True,
            )
            proc.start()
            child.close()  # only the worker holds it now: a worker that dies gives EOF here, not a hang
            self.conns.append(parent)
            self.procs.append(proc)
            _PARENT_ENDS.add(parent)
        # Closed at interpreter exit or when garbage collected, if the user never calls close().
        self._finalizer = weakref.finalize(self, _shutdown, self.conns, self.procs)
        try:
            for k, c in enumerate(self.conns):
                msg = self._recv(k)
                if msg != "ready":
                    raise WorkerError(f"scene worker {k} did not start: {msg!r}")
        except BaseException:
            self.close()
            raise

    def _recv(self, k: int):
        """Reply of worker k; a worker error or a vanished worker raises WorkerError (one line)."""
        try:
            msg = self.conns[k].recv()
        except (EOFError, OSError):
            proc = self.procs[k]
            proc.join(timeout=1.0)
            raise WorkerError(f"scene worker {k} (pid {proc.pid}) exited unexpectedly (exit code {proc.exitcode})") from None
        if _is_error(msg):
            raise WorkerError(f"scene worker {k}: {msg[1]}")
        return msg

    def _broadcast(self, cmd, arg=None):
        for k, c in enumerate(self.conns):
            try:
                c.send((cmd, arg))
            except (BrokenPipeError, OSError):
                self._recv(k)  # raises: the worker is gone
        busy = [self._recv(k) for k in range(len(self.conns))]
        # Worker compute time (max = the slowest worker, the one the batch waits for).
        self.busy[cmd + "_max"] += max(busy)
        self.busy[cmd + "_mean"] += sum(busy) / len(busy)

    def reset(self, mask, setups: SceneSetups):
        """Reset the masked scenes, setups holding one row per masked scene (in order); returns every state."""
        a = self.a
        a["reset_mask"][:] = mask
        write_setups(a, np.flatnonzero(mask), setups)
        if self.local is not None:
            self.local.reset()
        else:
            self._broadcast("reset")
        return a["state"].copy()

    def set_active(self, active) -> None:
        """Which scenes step() simulates (N bools); the others keep their state until made active again."""
        self.a["active"][:] = active

    def step(self, q_cmd, grip_cmd, n_substeps: int, tau_max=None) -> np.ndarray:
        if self.capped and tau_max is None:  # the workers would read caps of zero: an arm with no force
            raise BookRLError(
                "ScenePool.step without tau_max: env.control.drive.wrench_limit is set, so the servo needs its torque "
                "caps (bookrl.control.drive.servo_torque_caps)"
            )
        self.a["q_cmd"][:] = q_cmd
        self.a["grip_cmd"][:] = grip_cmd
        if tau_max is not None:
            self.a["tau_max"][:] = tau_max
        if self.local is not None:
            self.local.step(n_substeps)
        else:
            self._broadcast("step", int(n_substeps))
        return self.a["state"].copy()

    def raw_step(self, n_substeps: int):
        if self.local is not None:
            self.local.raw_step(n_substeps)
        else:
            self._broadcast("raw", int(n_substeps))

    def render(self, i: int, **kwargs) -> np.ndarray:
        if self.local is not None:
            return self.local.scenes[i].render(**kwargs)
        for k, (lo, hi) in enumerate(self.bounds):
            if lo <= i < hi:
                self.conns[k].send(("render", (i, kwargs)))
                return self._recv(k)
        raise IndexError(i)

    def close(self):
        if self.kept_open:  # by ScenePools, for the next run
            return
        if self.local is not None:
            self.local.close()
            self.local = None
        finalizer = getattr(self, "_finalizer", None)
        if finalizer is not None and finalizer.alive:
            finalizer()  # _shutdown(conns, procs), once
        else:
            _shutdown(self.conns, self.procs)
        self.conns, self.procs = [], []
