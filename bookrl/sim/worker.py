"""The scene worker: its process hygiene and its command loop over a group of scenes.

A worker (bookrl.sim.pool starts W of them) holds the PyBullet clients of scenes [lo, hi) and the shared
arrays; it answers the commands of its pipe (step, raw, reset, render, close) one at a time. The same
scene group runs in the main process when a pool has no workers.
"""

from __future__ import annotations

import os
import time

import numpy as np

from bookrl.control.drive import has_torque_caps
from bookrl.sim.scene import BookScene
from bookrl.sim.setup import read_setup


def _view(raws, n, fields):
    return {
        name: np.frombuffer(raws[name], dtype=dtype, count=int(n * np.prod(shape, dtype=np.int64))).reshape((n,) + shape)
        for name, (shape, dtype) in fields.items()
    }


class SceneGroup:
    """Scenes [lo, hi) and the shared arrays: the work of one worker (or of the main process)."""

    def __init__(self, robot, env_cfg, lo, hi, arrays):
        self.lo, self.hi = lo, hi
        self.a = arrays
        self.scenes = [BookScene(robot, env_cfg) for _ in range(lo, hi)]
        # servo torque caps travel per step only when the drive has a wrench limit (InsertionTask computes them)
        self.capped = has_torque_caps(env_cfg["control"]["drive"])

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


PARENT_POLL_S = 1.0  # a worker checks this often whether its parent still exists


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


def worker_main(conn, robot, env_cfg, n, lo, hi, raws, fields, parent_pid, inherited=()):
    _detach_from_parent(inherited)
    try:
        group = SceneGroup(robot, env_cfg, lo, hi, _view(raws, n, fields))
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
