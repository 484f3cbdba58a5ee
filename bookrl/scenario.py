"""Scenarios: everything that differs between episodes, as data. The only place randomness lives.

A scenario batch is a dict of numpy arrays with a leading row dimension. Row `i` of a batch drawn
with `seed` depends only on (seed, i): the first K rows of an n-row draw equal a K-row draw, and a
condition is reproducible from its two integers alone.
"""

from __future__ import annotations

import numpy as np

from bookrl.errors import BookRLError, require

NUM_NEIGHBOURS = 11  # 11 books bound the 10 possible insertion gaps of the row

# Scalar perturbation fields: name -> key of the range in cfg.perturbation and unit conversion.
PERTURBATIONS = {
    "p_depth": ("depth_m", 1.0),
    "p_lateral": ("lateral_m", 1.0),
    "p_vertical": ("vertical_m", 1.0),
    "p_yaw": ("yaw_deg", np.pi / 180.0),
    "p_pitch": ("pitch_deg", np.pi / 180.0),
    "p_roll": ("roll_deg", np.pi / 180.0),
    "g_depth": ("grasp_depth_m", 1.0),
    "g_vertical": ("grasp_vertical_m", 1.0),
    "g_pitch": ("grasp_pitch_deg", np.pi / 180.0),
    "e_lateral": ("slot_lateral_m", 1.0),
    "e_yaw": ("slot_yaw_deg", np.pi / 180.0),
}
STAGES = ("narrow", "broad")


def _uniform(rng, lo_hi, size=None):
    lo, hi = float(lo_hi[0]), float(lo_hi[1])
    return rng.uniform(lo, hi, size)


def perturbation_draw(rng, env_cfg, name: str, factor: float) -> np.float64:
    """One scalar perturbation field (PERTURBATIONS): uniform in +-its range in env.perturbation, times
    factor, in SI units (m, rad). Every bank's draw and the paired protocol's slot errors come from here."""
    key, unit = PERTURBATIONS[name]
    return np.float64(rng.uniform(-1.0, 1.0) * float(env_cfg.perturbation[key]) * unit * factor)


GRAVITY_M_S2 = 9.81
MAX_BOOK_DRAWS = 1000  # draws of a book under env.book.max_hold_torque_per_mu_nm before the ranges are called hopeless


def hold_torque_per_mu(mass_kg, depth_m, friction, g_depth_m, g_vertical_m, rear_face_behind_tcp_m):
    """Gravity torque of a held book about the grasp over its friction coefficient (N m): its weight at its
    centre's distance from the fingers (the book in the TCP frame, task.start_pose: half its depth less the
    rear face's offset behind the TCP plus the grasp depth offset, and the vertical grasp offset)."""
    lever = np.hypot(np.asarray(depth_m) / 2 - rear_face_behind_tcp_m + g_depth_m, g_vertical_m)
    return np.asarray(mass_kg) * GRAVITY_M_S2 * lever / np.asarray(friction)


def _draw_book(rng, ranges):
    size = np.array([_uniform(rng, ranges.depth_m), _uniform(rng, ranges.thickness_m), _uniform(rng, ranges.height_m)])
    mass = np.float64(_uniform(rng, ranges.density_kg_m3) * np.prod(size))
    return size, mass, np.float64(_uniform(rng, ranges.lateral_friction))


def sample_row(
    env_cfg,
    seed: int,
    index: int,
    clearance_m: float,
    scale: float,
    stage: str,
    dof: int,
    random_book: bool | None = None,
    hold_limit_nm: float | None = None,
) -> dict:
    """One condition from (seed, index). Order of draws is fixed: changing it changes every bank hash.

    random_book: None = env_cfg.book.randomize; the book draws come last, so a fixed-book row is unchanged.
    hold_limit_nm: None = env_cfg.book.max_hold_torque_per_mu_nm (math.inf: no limit); a drawn book above it
    is drawn again from the same stream, so a row whose first book is under the limit is the row without one.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))
    shelf, book = env_cfg.shelf, env_cfg.book
    n_loc = int(shelf.num_locations)
    row = {
        "seed": np.int64(seed),
        "index": np.int64(index),
        "slot_index": np.int64(rng.integers(n_loc)),
        "clearance_m": np.float64(clearance_m),
        "perturbation_scale": np.float64(scale),
        "neigh_thickness": _uniform(rng, shelf.neighbour_thickness_m, NUM_NEIGHBOURS),
        "neigh_height": _uniform(rng, shelf.neighbour_height_m, NUM_NEIGHBOURS),
        "neigh_recess": _uniform(rng, shelf.neighbour_recess_m, NUM_NEIGHBOURS),
        "gaps": _uniform(rng, shelf.other_gap_m, n_loc),
    }
    factor = scale * (float(env_cfg.narrow_factor) if stage == "narrow" else 1.0)
    for name in PERTURBATIONS:
        row[name] = perturbation_draw(rng, env_cfg, name, factor)
    row["joint_noise"] = rng.uniform(-1.0, 1.0, dof) * float(env_cfg.perturbation.joint_rad) * factor
    # Book geometry and contact: the default book, or (env.book.randomize / a bank's book_random) drawn
    # from env.book.ranges, with the mass from a drawn density so that it follows the size.
    if bool(book.get("randomize", False)) if random_book is None else random_book:
        limit = book.get("max_hold_torque_per_mu_nm", None) if hold_limit_nm is None else hold_limit_nm
        limit = np.inf if limit is None else float(limit)
        rear = float(env_cfg.grasp.rear_face_behind_tcp_m)
        for _ in range(MAX_BOOK_DRAWS):
            size, mass, friction = _draw_book(rng, book.ranges)
            if hold_torque_per_mu(mass, size[0], friction, row["g_depth"], row["g_vertical"], rear) <= limit:
                break
        else:
            raise BookRLError(
                f"env.book.max_hold_torque_per_mu_nm={limit:g}: no book of env.book.ranges under it in {MAX_BOOK_DRAWS} draws"
            )
        row["book_size"], row["book_mass"], row["book_friction"] = size, mass, friction
    else:
        row["book_size"] = np.array([book.depth_m, book.thickness_m, book.height_m], dtype=np.float64)
        row["book_mass"] = np.float64(book.mass_kg)
        row["book_friction"] = np.float64(book.lateral_friction)
    row["gaps"][row["slot_index"]] = row["book_size"][1] + clearance_m
    return row


def stack_rows(rows: list[dict]) -> dict:
    return {k: np.stack([np.asarray(r[k]) for r in rows]) for k in rows[0]}


def sample_scenarios(
    env_cfg,
    seed: int,
    n: int,
    clearance_m: float,
    scale: float,
    stage: str,
    dof: int,
    start: int = 0,
    random_book: bool | None = None,
    hold_limit_nm: float | None = None,
) -> dict:
    validate(clearance_m, scale, stage)
    return stack_rows(
        [sample_row(env_cfg, seed, start + i, clearance_m, scale, stage, dof, random_book, hold_limit_nm) for i in range(n)]
    )


class ScenarioStream:
    """A task's training conditions: row i of the stream is (seed, i); the curriculum stage and the
    perturbation scale can change between draws (bookrl.training switches the stage mid-run)."""

    def __init__(self, env_cfg, seed: int, dof: int):
        self.env_cfg, self.dof = env_cfg, int(dof)
        self.seed, self.counter = int(seed), 0
        self.clearance_m = float(env_cfg.clearance_mm) / 1000.0
        self.scale, self.stage = float(env_cfg.perturbation_scale), str(env_cfg.curriculum_stage)

    def next(self, k: int) -> dict:
        """The next k conditions of the stream."""
        rows = sample_scenarios(
            self.env_cfg, self.seed, k, self.clearance_m, self.scale, self.stage, self.dof, start=self.counter
        )
        self.counter += k
        return rows

    def reseed(self, seed: int) -> None:
        self.seed, self.counter = int(seed), 0

    def set_curriculum(self, stage: str | None = None, scale: float | None = None) -> None:
        stage = self.stage if stage is None else str(stage)
        scale = self.scale if scale is None else float(scale)
        validate(self.clearance_m, scale, stage)
        self.stage, self.scale = stage, scale


def validate(clearance_m: float, scale: float, stage: str) -> None:
    require(
        np.isfinite(clearance_m) and 0.0 < clearance_m <= 0.03,
        f"clearance {clearance_m * 1000:g} mm is impossible; allowed: 0 < clearance_mm <= 30",
    )
    require(
        np.isfinite(scale) and 0.0 <= scale <= 3.0,
        f"perturbation_scale {scale:g} not allowed; allowed: 0 <= perturbation_scale <= 3",
    )
    require(stage in STAGES, f"curriculum stage '{stage}' unknown; allowed: {', '.join(STAGES)}")


def take(batch: dict, idx) -> dict:
    return {k: v[idx] for k, v in batch.items()}


# ------------------------------------------------------------------ paired conditions

# The 10 start perturbations of the paired study (paper Table III): (lateral sign, yaw sign).
PAIRED_PERTURBATIONS = ((0, 0), (0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))
PAIRED_STAGE = "broad"  # stage of the shelf draw (scale 0); its start perturbations are replaced below
PAIRED_FILL_STREAM = 1  # third word of the fill draw's seed (seed, layout, 1): apart from sample_row's (seed, index)
# protocol.slot_error: none (the paper's conditions) | drawn (each condition also carries a perceived-slot-frame
# error, e_lateral and e_yaw, drawn as every bank draws them at perturbation scale 1 from (seed, condition, 2))
PAIRED_SLOT_ERRORS = ("none", "drawn")
PAIRED_SLOT_ERROR_STREAM = 2
SLOT_ERROR_FIELDS = ("e_lateral", "e_yaw")


def paired_scenarios(
    env_cfg,
    dof: int,
    clearances_m,
    locations,
    lateral_m: float,
    yaw_deg: float,
    seed: int,
    shared_layout: bool,
    slot_error: str = "none",
) -> dict:
    """The matched conditions of the paired protocol: len(clearances_m) levels x 10 perturbations.

    Condition k = 10 * level + i has perturbation PAIRED_PERTURBATIONS[i] and its target gap at slot
    locations[(i + level) % len(locations)], so every level-location pair appears. The shelf comes
    from sample_row(seed, layout) with layout 0 for every condition when shared_layout (one physical
    shelf), else layout k; the gap that draw opened at its own slot index is closed to an ordinary
    between-book gap drawn from (seed, layout, 1), so exactly one gap of the row is the target. Every
    start perturbation is zero except p_lateral (+-lateral_m) and p_yaw (+-yaw_deg). Extra integer
    columns: level (index into clearances_m), perturbation (0..9).

    slot_error "drawn": condition k also gets the perceived-slot-frame error of every other bank (e_lateral,
    e_yaw: uniform over the training range, scale 1) from its own stream (seed, k, PAIRED_SLOT_ERROR_STREAM),
    so the rest of the row is that of "none" and condition k's error does not depend on the shelf layout.
    """
    require(
        slot_error in PAIRED_SLOT_ERRORS, f"paired: slot_error '{slot_error}' unknown; allowed: {', '.join(PAIRED_SLOT_ERRORS)}"
    )
    n_loc = int(env_cfg.shelf.num_locations)
    for s in locations:
        require(0 <= s < n_loc, f"paired: location {s} not allowed; slot indices are 0 to {n_loc - 1}")
    for c in clearances_m:
        validate(c, 0.0, PAIRED_STAGE)
    rows = []
    for level, clearance_m in enumerate(clearances_m):
        for i, signs in enumerate(PAIRED_PERTURBATIONS):
            k = len(rows)
            row = _paired_shelf(
                env_cfg, dof, seed, 0 if shared_layout else k, clearance_m, int(locations[(i + level) % len(locations)])
            )
            row["index"] = np.int64(k)
            row["p_lateral"] = np.float64(signs[0] * float(lateral_m))
            row["p_yaw"] = np.float64(np.radians(signs[1] * float(yaw_deg)))
            row["level"] = np.int64(level)
            row["perturbation"] = np.int64(i)
            if slot_error == "drawn":
                stream = np.random.default_rng(np.random.SeedSequence([int(seed), k, PAIRED_SLOT_ERROR_STREAM]))
                for name in SLOT_ERROR_FIELDS:
                    row[name] = perturbation_draw(stream, env_cfg, name, 1.0)
            rows.append(row)
    return stack_rows(rows)


def _paired_shelf(env_cfg, dof: int, seed: int, layout: int, clearance_m: float, slot: int) -> dict:
    """Row `layout` of `seed` with its target gap moved to `slot` and every start perturbation zero."""
    row = sample_row(env_cfg, seed, layout, clearance_m, 0.0, PAIRED_STAGE, dof)
    gaps = row["gaps"].copy()
    drawn = int(row["slot_index"])
    if drawn != slot:  # sample_row opened its own target gap: close it to an ordinary gap between books
        fill = np.random.default_rng(np.random.SeedSequence([int(seed), int(layout), PAIRED_FILL_STREAM]))
        gaps[drawn] = _uniform(fill, env_cfg.shelf.other_gap_m)
    gaps[slot] = row["book_size"][1] + clearance_m
    row["slot_index"] = np.int64(slot)
    row["gaps"] = gaps
    row["clearance_m"] = np.float64(clearance_m)
    row["perturbation_scale"] = np.float64(0.0)
    for name in PERTURBATIONS:
        row[name] = np.float64(0.0)
    row["joint_noise"] = np.zeros(dof)
    return row
