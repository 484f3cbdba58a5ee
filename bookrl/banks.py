"""Frozen scenario banks: the same conditions for every controller, checked by content hash.

A bank is generated deterministically from (name, seed, n, clearance, perturbation scale, fixed or
random book) and the
task's randomisation ranges in `conf/env`. `banks/manifest.json` (in git) records each bank's
recipe and the SHA-256 of its content; the arrays themselves are regenerated on first use into
`outputs/banks/` and verified against that hash on every load, so a change to the sampling code or
to the ranges cannot silently change a benchmark.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import zipfile

import numpy as np

from bookrl.errors import BookRLError, require
from bookrl.robot import REPO_ROOT
from bookrl.scenario import sample_scenarios

MANIFEST = REPO_ROOT / "banks" / "manifest.json"
CACHE_DIR = REPO_ROOT / "outputs" / "banks"

# The largest gravity torque per unit friction (N m) of a book the xArm7 gripper (40 N per finger) holds at rest:
# measured (experiments/grasp/grasp_hold.py, first 200 of the unrestricted deployment draw), every book under it held, the
# smallest that slipped at 0.873. conf/experiment/deployment.yaml trains on the same limit (tested).
XARM7_HOLD_LIMIT_NM = 0.85

# name -> recipe. Sweep banks share one seed so that sweep points differ only in the swept value.
RECIPES = {
    "controller_3mm": dict(seed=3001, n=2000, clearance_mm=3.0, perturbation_scale=1.0),
    "deploy_3p84mm": dict(seed=3002, n=512, clearance_mm=3.84, perturbation_scale=1.0),
    **{f"clearance_{c}mm": dict(seed=3003, n=500, clearance_mm=float(c), perturbation_scale=1.0) for c in (1, 2, 3, 4, 5)},
    **{
        f"perturbation_{s.replace('.', 'p')}": dict(seed=3004, n=500, clearance_mm=3.0, perturbation_scale=float(s))
        for s in ("0.0", "0.5", "1.0", "1.5")
    },
    "easy_5mm": dict(seed=3005, n=16, clearance_mm=5.0, perturbation_scale=0.0),
    # Book variation (env.book.ranges): every condition its own book; the others use the default book.
    "books_3mm": dict(seed=3007, n=500, clearance_mm=3.0, perturbation_scale=1.0, book_random=True),
    # The deployment conditions (+experiment=deployment): varied books, at the training clearance and
    # at the deployment-matched 3.84 mm. The robot, the 20 Hz rate and the movable neighbours are env settings
    # of the experiment, not rows: the same rows serve every robot (their joint noise has the arm's 7 dof).
    # Their books are the ones the xArm7's gripper holds (book_hold_limit_nm = env.book.max_hold_torque_per_mu_nm,
    # experiments/grasp/results/grasp_hold.md): in the unrestricted ranges 30 % of them slip out at rest.
    "deploy_xarm7_3mm": dict(
        seed=3008, n=500, clearance_mm=3.0, perturbation_scale=1.0, book_random=True, book_hold_limit_nm=XARM7_HOLD_LIMIT_NM
    ),
    "deploy_xarm7_3p84mm": dict(
        seed=3009, n=512, clearance_mm=3.84, perturbation_scale=1.0, book_random=True, book_hold_limit_nm=XARM7_HOLD_LIMIT_NM
    ),
    # A second draw of deploy_xarm7_3p84mm (another seed, the same recipe), added after the two above had been used to
    # diagnose and choose the deployment rules (experiments/deployment/results/release_floor.md): the check that a rule
    # chosen on them carries over to conditions it was not chosen on.
    "deploy_xarm7_3p84mm_b": dict(
        seed=3010, n=512, clearance_mm=3.84, perturbation_scale=1.0, book_random=True, book_hold_limit_nm=XARM7_HOLD_LIMIT_NM
    ),
    # A third draw, added after _b had checked the release floor, the substep ramp and the force cap: the check for
    # the fine-tune under the margin conditions (experiments/deployment/results/margin_finetune.md), whose checkpoint was
    # chosen on deploy_xarm7_3p84mm.
    "deploy_xarm7_3p84mm_c": dict(
        seed=3011, n=512, clearance_mm=3.84, perturbation_scale=1.0, book_random=True, book_hold_limit_nm=XARM7_HOLD_LIMIT_NM
    ),
}


def content_hash(rows: dict) -> str:
    h = hashlib.sha256()
    for key in sorted(rows):
        arr = np.ascontiguousarray(rows[key])
        h.update(key.encode())
        h.update(str(arr.dtype).encode())
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def generate(name: str, env_cfg, dof: int, recipe: dict | None = None) -> dict:
    recipe = recipe or recipe_of(name)
    return sample_scenarios(
        env_cfg,
        recipe["seed"],
        recipe["n"],
        recipe["clearance_mm"] / 1000.0,
        recipe["perturbation_scale"],
        "broad",
        dof,
        random_book=bool(recipe.get("book_random", False)),
        hold_limit_nm=recipe.get("book_hold_limit_nm", math.inf),
    )


def recipe_of(name: str) -> dict:
    require(name in RECIPES, f"bank '{name}' not found; available: {', '.join(RECIPES)}")
    return RECIPES[name]


FIX_MANIFEST = "restore it with git checkout banks/manifest.json (or, after an intended change, python -m bookrl.banks --write)"


def read_manifest() -> dict:
    if not MANIFEST.exists():
        return {}
    try:
        data = json.loads(MANIFEST.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        where = f" (line {err.lineno}, column {err.colno}: {err.msg})" if isinstance(err, json.JSONDecodeError) else ""
        raise BookRLError(f"banks/manifest.json is not valid JSON{where}; {FIX_MANIFEST}") from None
    require(isinstance(data, dict), f"banks/manifest.json is not a JSON object of banks; {FIX_MANIFEST}")
    return data


def check_entry(name: str, entry, recipe: dict) -> str:
    """The manifest's record of a bank agrees with the recipe in this file; returns its hash."""
    require(
        isinstance(entry, dict) and isinstance(entry.get("sha256"), str),
        f"bank '{name}' has no hash in banks/manifest.json; run python -m bookrl.banks --write",
    )
    for key in ("seed", "n", "clearance_mm", "perturbation_scale", "book_random", "book_hold_limit_nm"):
        want = recipe.get(key, False if key == "book_random" else None)
        got = entry.get(key, False if key == "book_random" else None)
        require(
            got == want,
            f"banks/manifest.json says bank '{name}' has {key}={got}, but its recipe "
            f"(bookrl/banks.py) has {key}={want}; {FIX_MANIFEST}",
        )
    return entry["sha256"]


def write_manifest(env_cfg, dof: int, names=None) -> dict:
    """Regenerate banks and record their hashes (run after an intended change to sampling)."""
    try:
        manifest = read_manifest()
    except BookRLError:  # an unreadable manifest is rewritten from the recipes
        manifest = {}
    for name in names or RECIPES:
        rows = generate(name, env_cfg, dof)
        manifest[name] = {**recipe_of(name), "sha256": content_hash(rows)}
    MANIFEST.parent.mkdir(parents=True, exist_ok=True)
    MANIFEST.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest


def read_cache(path, expected: str) -> dict | None:
    """Rows of a cache file if it is readable and has the expected hash; None otherwise (missing,
    truncated, overwritten or stale: the caller regenerates it)."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            rows = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
        return None
    return rows if rows and content_hash(rows) == expected else None


def write_cache(path, rows: dict) -> None:
    """Atomically: a temporary file unique to this process and call, then os.replace (concurrent
    first use by several processes writes several temporaries; the last rename wins, all equal)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **rows)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the cache is as readable as the rest of outputs/
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def load(name: str, env_cfg, dof: int) -> tuple[dict, dict]:
    """Rows and recipe of a bank, verified against the manifest hash; a bad cache file is regenerated."""
    recipe = recipe_of(name)
    expected = check_entry(name, read_manifest().get(name), recipe)
    path = CACHE_DIR / f"{name}.npz"
    rows = read_cache(path, expected)
    if rows is None:
        rows = generate(name, env_cfg, dof)
        got = content_hash(rows)
        if got != expected:
            raise BookRLError(
                f"bank '{name}' regenerates with sha256 {got} but banks/manifest.json says "
                f"{expected}: the sampling code or the env ranges changed"
            )
        write_cache(path, rows)
    return rows, recipe


if __name__ == "__main__":  # python -m bookrl.banks: the listing command lives in bookrl.banks_command
    from bookrl.banks_command import run

    run()
