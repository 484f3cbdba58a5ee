"""N scenes spread over W worker processes, behind one batched interface.

    pool = ScenePool(robot, env_cfg, N, W)             # built (~50-80 ms per scene), used, closed
    with ScenePools() as pools:                         # a protocol's runs: one pool per setting
        pool = pools.get(robot, env_cfg, N, W)           # built once, handed out again to the next run

Why not TorchRL's ParallelEnv: each control step needs ONE batched IK call over all N scenes
(pytorch-kinematics costs ~1 ms per call regardless of batch size), so the batch must come back to
this process between the policy and the physics. Workers here hold PyBullet clients only; commands
go over a pipe, arrays through shared memory (no pickling on the hot path).
W = 0 runs every scene in this process (tests, debugging).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
import weakref
from collections import defaultdict

import numpy as np

from bookrl.errors import BookRLError
from bookrl.robot import RobotSpec
from bookrl.sim.scene import BookScene
from bookrl.sim.setup import SceneSetups, read_setup, setup_fields, write_setups
from bookrl.sim.state import StateLayout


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


def _view(raws, n, fields):
    return {
        name: np.frombuffer(raws[name], dtype=dtype, count=int(n * np.prod(shape, dtype=np.int64))).reshape((n,) + shape)
        for name, (shape, dtype) in fields.items()
    }


class _SceneGroup:
    """Scenes [lo, hi) and the shared arrays: the work of one worker (or of the main process)."""

    def __init__(self, robot, env_cfg, lo, hi, arrays):
        self.lo, self.hi = lo, hi
        self.a = arrays
        self.scenes = [BookScene(robot, env_cfg) for _ in range(lo, hi)]
        # servo torque caps travel per step only when the drive has a wrench limit (InsertionTask computes them)
        self.capped = env_cfg["control"]["drive"]["wrench_limit"] is not None

    def reset(self):
        a = self.a
        for k, scene in enumerate(self.scenes):
            i = self.lo + k
            if not a["reset_mask"][i]:
                continue
            scene.reset(read_setup(a, i))
            scene.read(a["state"][i])

    def step(self, n_substeps):
        a = self.a
        for k, scene in enumerate(self.scenes):
            i = self.lo + k
            if not a["active"][i]:
                continue
            scene.step(a["q_cmd"][i], int(a["grip_cmd"][i]), n_substeps, a["tau_max"][i] if self.capped else None)
            scene.read(a["state"][i])

    def raw_step(self, n_substeps):
        for scene in self.scenes:
            scene.raw_step(n_substeps)

    def close(self):
        for s in self.scenes:
            s.close()


# Parent ends of every live pool's pipes in this process. A forked worker inherits copies of all of them;
# it closes them at once, so that the death of the parent is seen (EOF) by every worker of every pool.
_PARENT_ENDS: "weakref.WeakSet" = weakref.WeakSet()
PARENT_POLL_S = 1.0  # a worker checks this often whether its parent still exists
CLOSE_TIMEOUT_S = 5.0


def _detach_from_parent(inherited) -> None:
    """A worker's process state before it builds anything."""
    import signal

    # Inherited descriptors first: with fork, this process holds the parent's end of its own pipe
    # (and of every other worker's); while it does, EOF never arrives when the parent dies.
    for c in inherited:
        try:
            c.close()
        except OSError:
            pass
    # Ctrl-C and a SIGTERM sent to the terminal's process group are for the parent, which decides when
    # workers stop (it may still need them to finish a batch and write a checkpoint): a process group of
    # its own keeps this worker out of them. A SIGTERM sent to this process (multiprocessing's exit
    # cleanup, `kill PID`) ends it.
    if hasattr(os, "setpgid"):
        try:
            os.setpgid(0, 0)
        except OSError:
            pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _next_command(conn, parent_pid):
    """(cmd, arg), or None once the parent is gone (pipe closed, or this process re-parented)."""
    try:
        # Poll with a timeout: a parent killed while another process still holds a copy of this
        # pipe (a fork of the parent outside this module) is noticed through its pid.
        while not conn.poll(PARENT_POLL_S):
            if os.getppid() != parent_pid:
                return None
        return conn.recv()
    except (EOFError, OSError):
        return None


def _serve(group, cmd, arg, lo):
    """Carry out one command; the reply is the busy time (s), an image, or ("error", one line)."""
    t0 = time.perf_counter()
    try:
        if cmd in ("step", "raw"):
            (group.step if cmd == "step" else group.raw_step)(arg)
        elif cmd == "reset":
            group.reset()
        elif cmd == "render":
            i, kwargs = arg
            return group.scenes[i - lo].render(**kwargs)
        else:
            return ("error", f"unknown command {cmd!r}")
        return time.perf_counter() - t0
    except Exception as err:  # noqa: BLE001  (the parent raises it; this worker stays usable)
        return ("error", f"{type(err).__name__}: {err}")


def _worker(conn, robot, env_cfg, n, lo, hi, raws, fields, parent_pid, inherited=()):
    _detach_from_parent(inherited)
    try:
        group = _SceneGroup(robot, env_cfg, lo, hi, _view(raws, n, fields))
    except Exception as err:  # noqa: BLE001  (reported to the parent as one line)
        conn.send(("error", f"{type(err).__name__}: {err}"))
        return
    conn.send("ready")
    while True:
        msg = _next_command(conn, parent_pid)
        if msg is None or msg[0] == "close":
            group.close()
            if msg is not None:
                conn.send(None)
            return
        try:
            conn.send(_serve(group, msg[0], msg[1], lo))
        except (BrokenPipeError, OSError):
            group.close()
            return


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
            self.local = _SceneGroup(robot, env_cfg, 0, self.n, self.a)
            return
        start = ctx.get_start_method()
        for lo, hi in self.bounds:
            parent, child = ctx.Pipe()
            # fork: the child closes its copies of the parent ends (its own and other pools'); spawn
            # inherits no descriptors.
            inherited = (list(_PARENT_ENDS) + self.conns + [parent]) if start == "fork" else []
            proc = ctx.Process(
                target=_worker, args=(child, robot, env_cfg, self.n, lo, hi, raws, fields, os.getpid(), inherited), daemon=True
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


class ScenePools:
    """Scene pools kept for the length of a `with` block, one per (robot, env config, scenes, workers).

    A protocol runs several controllers on the same banks with the same env; a fresh pool for each run
    rebuilt every PyBullet client (connect alone ~20-50 ms, a scene ~50-80 ms: ~5 s for 64 scenes,
    measured), which was ~40 builds of the reproduce command. A pool handed out again is as good as a
    new one: every reset restores each scene's pristine snapshot, so a row's outcome does not depend on
    what its scene ran before (tested: a shared pool gives the same results as fresh ones). A pool
    from here ignores close() (a task's, an env's) until the block ends.
    """

    def __init__(self):
        self._pools: dict[tuple, ScenePool] = {}
        self.built = 0  # pools built (the rest of the get() calls were served from the cache)

    @staticmethod
    def _key(robot: RobotSpec, env_cfg: dict, num_envs: int, num_workers: int) -> tuple:
        return (repr(robot), json.dumps(env_cfg, sort_keys=True, default=str), int(num_envs), int(num_workers))

    def get(self, robot: RobotSpec, env_cfg: dict, num_envs: int, num_workers: int) -> ScenePool:
        """The pool of this setting, built on first use; every scene active, as in a new pool."""
        key = self._key(robot, env_cfg, num_envs, num_workers)
        pool = self._pools.get(key)
        if pool is None:
            pool = self._pools[key] = ScenePool(robot, env_cfg, num_envs, num_workers)
            pool.kept_open = True
            self.built += 1
        pool.set_active(True)
        return pool

    def close(self) -> None:
        pools, self._pools = list(self._pools.values()), {}
        for pool in pools:
            pool.kept_open = False
            pool.close()

    def __enter__(self) -> ScenePools:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
