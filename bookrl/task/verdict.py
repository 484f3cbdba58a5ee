"""The two success verdicts of every scene, control step by control step.

success_paper: the paper's seven criteria (bookrl.task.success.evaluate_success, lateral containment in
    the original slot) held for `hold_updates` consecutive control updates at some step of the episode,
    before any fault or failure (the paper's definition).
success: the task's verdict, what the env reports as "success" and the reward's success bonus pays for.
    It also requires that the book never sank deeper than `max_overlap_mm` (env.success; the episode's deepest
    lateral overlap with anything but the robot, bookrl.sim.contacts) into a neighbour or a wall up to the step it
    is reached: a book that passed through what holds it is `penetrated`, not seated (null: no bound).
    Fixed neighbours (env.neighbours=static, the paper): success_paper reached without penetration, and the
    episode ends when success_paper is reached, as it always did.
    Movable neighbours (dynamic): the same criteria held as long, with lateral containment judged against
    the gap as it ends up, between the slot-side faces of the two books adjacent to the slot in their
    poses now (bookrl.task.disturbance.gap_margin), and no neighbour knocked off or toppled at any step up
    to then (bookrl.task.disturbance.disturbed); once reached it stays reached.
With movable neighbours the episode ends only when both verdicts are known (the task's reached or made
impossible by a disturbance, and the paper's reached), at a fault or failure, or at the timeout: the two
verdicts are judged on one and the same trajectory, and success_paper is exactly what an episode ended by
the paper's criteria alone would report. The episode's numbers (its results row) are those of the step the task's
verdict was decided at: where that verdict is reached, they are frozen there (`freeze`, `judged_*`), and what the
scene does afterwards, while the paper's verdict is awaited, counts for that verdict only.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from bookrl.task.disturbance import DisturbanceThresholds, NeighboursNow, disturbed, gap_margin
from bookrl.task.success import CRITERIA, SuccessCheck, SuccessThresholds


class Verdict(NamedTuple):
    success: np.ndarray  # (N,) bool, the task's verdict reached at this step or before
    newly: np.ndarray  # (N,) bool, the task's verdict reached at this step (what the success bonus pays for)
    success_paper: np.ndarray  # (N,) bool, the paper's verdict reached at this step or before
    penetrated: np.ndarray  # (N,) bool, the book sank deeper than max_overlap_mm at this step or before
    disturbed: np.ndarray  # (N,) bool, a neighbour knocked off or toppled so far this episode
    decided: np.ndarray  # (N,) bool, both verdicts are known: the episode is over as far as they go
    check: SuccessCheck  # the criteria the task's verdict was judged on this step


def needs_contacts(env_cfg) -> bool:
    """Whether the task itself needs the book's contact measurement (bookrl.sim.contacts): the verdict bounds the
    overlap (success.max_overlap_mm) or the reward penalises it (reward.overlap_per_mm)."""
    return env_cfg.success.get("max_overlap_mm") is not None or float(env_cfg.reward.get("overlap_per_mm", 0.0)) > 0.0


def with_gap(check: SuccessCheck, margin: np.ndarray) -> SuccessCheck:
    """`check` with lateral containment judged by `margin` (m, >= 0 inside the final gap)."""
    flags = {**check.flags, "lateral_inside": margin >= 0.0}
    flags["all"] = np.logical_and.reduce([flags[k] for k in CRITERIA])
    return SuccessCheck(flags, {**check.values, "gap_margin_m": margin})


class Verdicts:
    def __init__(self, n: int, dynamic: bool, success: SuccessThresholds, disturbance: DisturbanceThresholds):
        self.dynamic, self.th, self.dist_th = dynamic, success, disturbance
        self.hold, self.hold_paper = np.zeros(n, int), np.zeros(n, int)
        self.paper_reached, self.reached = np.zeros(n, bool), np.zeros(n, bool)
        self.disp_max, self.tilt_max, self.off_max = np.zeros(n), np.zeros(n), np.zeros(n)  # m, rad, books off
        self.lateral_margin, self.gap_margin = np.full(n, np.nan), np.full(n, np.nan)  # m, the last step's
        self.frozen: dict = {}  # metric -> (N,) its value at the step the task's verdict was reached (dynamic)
        self.frozen_steps = np.zeros(n, int)

    @classmethod
    def for_env(cls, n: int, env_cfg, success: SuccessThresholds) -> "Verdicts":
        """The verdicts of n scenes of this env config (env.neighbours, env.disturbance)."""
        return cls(n, str(env_cfg.neighbours) == "dynamic", success, DisturbanceThresholds.from_cfg(env_cfg.disturbance))

    def reset(self, idx) -> None:
        self.hold[idx] = self.hold_paper[idx] = 0
        self.paper_reached[idx] = self.reached[idx] = False
        self.disp_max[idx] = self.tilt_max[idx] = self.off_max[idx] = 0.0
        self.lateral_margin[idx] = self.gap_margin[idx] = np.nan

    def penetrated(self, overlap_m) -> np.ndarray:
        """(N,) bool: the episode's deepest lateral overlap (m, None = not measured) is beyond max_overlap_mm."""
        bound = self.th.max_overlap_mm
        if bound is None:
            return np.zeros(len(self.hold), bool)
        if overlap_m is None:
            raise ValueError("success.max_overlap_mm needs the contact measurement (env.contact.metrics=true)")
        return np.asarray(overlap_m) * 1000.0 > bound

    def update(self, paper: SuccessCheck, s, book_size, now: NeighboursNow, ended, overlap_m=None) -> Verdict:
        """paper: the paper's criteria this step; s: true-slot-frame task state; now: the neighbours after the
        step (its gap faces unused with fixed ones); ended: a fault or failure this step (no success then);
        overlap_m: the episode's deepest lateral overlap so far (m; None when not measured and not bounded)."""
        hold_n = self.th.hold_updates
        pen = self.penetrated(overlap_m)
        self.hold_paper = np.where(paper.flags["all"], self.hold_paper + 1, 0)
        self.paper_reached |= (self.hold_paper >= hold_n) & ~ended
        self.lateral_margin = paper.values["lateral_margin_m"]
        if not self.dynamic:
            self.disp_max = np.maximum(self.disp_max, now.disp)
            self.gap_margin = self.lateral_margin
            self.hold = self.hold_paper
            done = self.paper_reached.copy()
            ok = done & ~pen
            return Verdict(ok, ok.copy(), done.copy(), pen, np.zeros_like(ended), done.copy(), paper)
        self.disp_max = np.maximum(self.disp_max, now.disp)
        self.tilt_max = np.maximum(self.tilt_max, now.tilt)
        self.off_max = np.maximum(self.off_max, now.knocked_off)
        self.gap_margin = gap_margin(s, book_size, now.faces, self.th.lateral_tolerance_m)
        check = with_gap(paper, self.gap_margin)
        self.hold = np.where(check.flags["all"], self.hold + 1, 0)
        hit = disturbed(self.tilt_max, self.off_max, self.dist_th, self.disp_max)
        newly = (self.hold >= hold_n) & ~ended & ~hit & ~pen & ~self.reached
        self.reached |= newly
        decided = (self.reached | hit | pen) & self.paper_reached
        return Verdict(self.reached.copy(), newly, self.paper_reached.copy(), pen & ~self.reached, hit, decided, check)

    def metrics(self) -> dict:
        """Per scene: the largest neighbour displacement (mm) and tilt (deg) and knocked-off count so far, the last
        step's lateral margins (mm) in the original slot and in the final gap (the same with fixed neighbours)."""
        return {
            "neighbour_disp_mm": self.disp_max * 1000,
            "neighbour_tilt_deg": np.degrees(self.tilt_max),
            "neighbours_knocked_off": self.off_max.copy(),
            "lateral_margin_mm": self.lateral_margin * 1000,
            "gap_margin_mm": self.gap_margin * 1000,
        }

    def freeze(self, newly: np.ndarray, metrics: dict, steps: np.ndarray) -> None:
        """Keep the episode's numbers and step count of the scenes whose task verdict was reached this step."""
        if not self.dynamic or not newly.any():
            return  # fixed neighbours: an episode ends when its verdict is reached
        for k, v in metrics.items():
            self.frozen.setdefault(k, np.zeros(len(newly)))[newly] = v[newly]
        self.frozen_steps[newly] = steps[newly]

    def judged_metrics(self, metrics: dict) -> dict:
        """The episode's numbers as judged: frozen where the task's verdict was reached (movable neighbours)."""
        if not self.dynamic or not self.reached.any():
            return metrics
        return {k: np.where(self.reached, self.frozen[k], v) for k, v in metrics.items()}

    def judged_steps(self, steps: np.ndarray) -> np.ndarray:
        """The episode's control steps as judged (a copy), like judged_metrics."""
        return np.where(self.reached, self.frozen_steps, steps) if self.dynamic else steps.copy()
