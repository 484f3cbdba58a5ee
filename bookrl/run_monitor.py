"""Between a run's batches: the trailing episode statistics, the stop signal, and the progress bar.

stats = EpisodeStats(window_frames, num_locations); stats.add(frames, batch); stats.scalars()   # add_episodes: from arrays
stop = StopFlag()          # SIGINT / SIGTERM: finish the batch, checkpoint, exit cleanly
progress = Progress.starting_at(frames, cfg.train)
"""

from __future__ import annotations

import collections
import signal
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from bookrl.task.success import FAILURE_MODES


class EpisodeStats:
    """Finished on-policy episodes in a trailing window of frames (the paper: last 1M transitions)."""

    def __init__(self, window_frames: int, num_locations: int):
        self.window = int(window_frames)
        self.num_locations = num_locations
        self.episodes = collections.deque()  # (frame, success, mode, slot, length)

    def add(self, frame: int, batch) -> int:
        nxt = batch["next"]
        done = nxt["done"].reshape(-1)
        if not done.any():
            return 0
        succ = nxt["success"].reshape(-1)[done].numpy()
        mode = nxt["failure_mode"].reshape(-1)[done].numpy()
        slot = nxt["slot_index"].reshape(-1)[done].numpy()
        length = nxt["episode_steps"].reshape(-1)[done].numpy()
        return self.add_episodes(frame, succ, mode, slot, length)

    def add_episodes(self, frame: int, success, mode, slot, length) -> int:
        """Episodes finished by `frame` (equal-length arrays: success, failure-mode index, slot, steps); the window
        then drops those older than window_frames. None finished: nothing changes (the window is not trimmed)."""
        if len(success) == 0:
            return 0
        for s, m, k, n in zip(success, mode, slot, length):
            self.episodes.append((frame, bool(s), int(m), int(k), int(n)))
        while self.episodes and self.episodes[0][0] < frame - self.window:
            self.episodes.popleft()
        return len(success)

    def scalars(self) -> dict:
        if not self.episodes:
            return {}
        e = np.array([x[1:] for x in self.episodes])
        succ, mode, slot, length = e[:, 0].astype(bool), e[:, 1], e[:, 2], e[:, 3]
        out = {"rollout/success_trailing": float(succ.mean()), "rollout/episodes_trailing": float(len(succ))}
        failed = mode[~succ]
        for i, name in enumerate(FAILURE_MODES[1:], start=1):
            out[f"rollout/failure_frac/{name}"] = float(np.mean(failed == i)) if len(failed) else 0.0
        for k in range(self.num_locations):
            if np.any(slot == k):
                out[f"rollout/success_loc/{k}"] = float(succ[slot == k].mean())
        if succ.any():
            out["rollout/success_length"] = float(length[succ].mean())
        return out


DUPLICATE_SIGNAL_S = 1.0  # a second signal this soon after the first is the same stop request


class StopFlag:
    """SIGINT / SIGTERM: finish the current batch, write a checkpoint, exit cleanly. A second signal more than
    DUPLICATE_SIGNAL_S later gives up at once; one within it is the same request (GNU `timeout` signals its
    child and then the child's process group, microseconds apart)."""

    def __init__(self):
        self.stop = False
        self.first_at = None  # time.monotonic() of the first signal
        self._prev = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._prev[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum, frame):
        if self.stop:
            if time.monotonic() - self.first_at < DUPLICATE_SIGNAL_S:
                return
            signal.signal(signum, self._prev[signum])  # a later second signal: give up at once
            raise KeyboardInterrupt
        self.stop, self.first_at = True, time.monotonic()
        print(f"\nsignal {signum}: checkpointing after this batch", file=sys.stderr)

    def restore(self):
        for sig, handler in self._prev.items():
            signal.signal(sig, handler)


@dataclass
class Progress:
    """Between batches: timing, the frame counts of the next checkpoint / evaluation, the progress bar."""

    frames_start: int
    next_ckpt: int
    next_eval: int | None
    evaluated_at: int | None = None  # frame count of the last evaluation (the final one is skipped if it is this)
    bar: Any = None
    tps: float = 0.0
    t_start: float = 0.0

    @classmethod
    def starting_at(cls, frames: int, t) -> "Progress":
        every, eval_every = int(t.checkpoint_every_frames), int(t.eval_every_frames)
        progress = cls(frames, (frames // every + 1) * every, (frames // eval_every + 1) * eval_every if eval_every > 0 else None)
        try:
            from tqdm import tqdm

            progress.bar = tqdm(
                total=int(t.total_frames), initial=frames, unit="fr", unit_scale=True, file=sys.stderr, dynamic_ncols=True
            )
        except ImportError:
            pass
        progress.t_start = time.time()
        return progress

    def show(self, n: int, scalars: dict) -> None:
        if self.bar is not None:
            self.bar.update(n)
            self.bar.set_postfix(tps=f"{self.tps:.0f}", success=f"{scalars.get('rollout/success_trailing', float('nan')):.3f}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
