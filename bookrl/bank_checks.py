"""What a configuration may ask of the frozen scenario banks (bookrl.banks): that the banks it names exist and
hold the conditions asked for, and that it does not override what a frozen bank fixes.

The bank rules run after the fields' own checks of their group (bookrl.config_schema.validate); `check_frozen_bank`
runs last, for the commands that evaluate on eval.bank or a protocol's banks.
"""

from __future__ import annotations

from omegaconf import OmegaConf

from bookrl import banks
from bookrl.config_fields import fail, show
from bookrl.errors import BookRLError
from bookrl.robot import REPO_ROOT


def _names() -> tuple:
    return tuple(banks.RECIPES)


def _size(name: str) -> int:
    return int(banks.RECIPES[name]["n"])


def eval_bank(data: dict) -> None:
    """eval.bank: a frozen bank or sampled; eval.n no more than the bank holds."""
    bank, n, names = data["eval"]["bank"], data["eval"]["n"], _names()
    if bank not in names + ("sampled",):
        raise BookRLError(
            f"eval.bank={show(bank)}: bank '{bank}' not found; available: {', '.join(names)}, "
            "or sampled (a fresh draw from seed + env.*)"
        )
    if n is not None and bank != "sampled" and n > _size(bank):
        fail("eval.n", n, f"bank '{bank}' has {_size(bank)} conditions")


def train_eval_bank(data: dict) -> None:
    """train.eval_bank: a frozen bank; train.eval_n no more than it holds."""
    bank, n, names = data["train"]["eval_bank"], data["train"]["eval_n"], _names()
    if bank not in names:
        raise BookRLError(f"train.eval_bank={show(bank)}: bank '{bank}' not found; available: {', '.join(names)}")
    if n > _size(bank):
        fail("train.eval_n", n, f"bank '{bank}' has {_size(bank)} conditions")


def protocol_banks(data: dict) -> None:
    """Each point's bank a frozen bank; protocol.n no more than each holds."""
    p, names = data["protocol"], _names()
    for i, pt in enumerate(p.get("points") or []):
        if pt.get("bank") not in names:
            raise BookRLError(
                f"protocol.points[{i}].bank={show(pt.get('bank'))}: bank '{pt.get('bank')}' not found; "
                f"available: {', '.join(names)}"
            )
        if p.get("n") is not None and p["n"] > _size(pt["bank"]):
            fail("protocol.n", p["n"], f"bank '{pt['bank']}' has {_size(pt['bank'])} conditions")


# ------------------------------------------------------------------ frozen banks fix their conditions

# The recipe's own keys (env key -> recipe key, the value the env key would have without a recipe).
_RECIPE_KEYS = {
    "clearance_mm": "clearance_mm",
    "perturbation_scale": "perturbation_scale",
    "book.randomize": "book_random",
    "book.max_hold_torque_per_mu_nm": "book_hold_limit_nm",
}
# Everything else a bank's rows are drawn from (bookrl.scenario.sample_row): the bank was drawn with the
# values of conf/env/default.yaml, so another value here would be ignored by the frozen rows.
_DRAWN_FROM = (
    "perturbation",
    "book.ranges",
    "book.depth_m",
    "book.thickness_m",
    "book.height_m",
    "book.mass_kg",
    "book.lateral_friction",
    "shelf.num_locations",
    "shelf.neighbour_thickness_m",
    "shelf.neighbour_height_m",
    "shelf.neighbour_recess_m",
    "shelf.other_gap_m",
)


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _default_env() -> dict:
    return OmegaConf.to_container(OmegaConf.load(REPO_ROOT / "conf" / "env" / "default.yaml"), resolve=True)


def frozen_banks_of(data: dict) -> list[tuple[str, str]]:
    """(config key, bank name) of the frozen banks this config evaluates on."""
    out = []
    if data.get("protocol") is not None:
        if data["protocol"].get("points"):
            out += [(f"protocol.points[{i}].bank", pt["bank"]) for i, pt in enumerate(data["protocol"]["points"])]
        return out  # protocols choose their banks; eval.bank is not used
    if data["eval"]["bank"] != "sampled":
        out.append(("eval.bank", data["eval"]["bank"]))
    return out


def check_frozen_bank(cfg, data: dict, explicit: set[str] | None = None) -> None:
    """A frozen bank fixes clearance, perturbation scale, book randomisation and every drawn range:
    setting one of them to another value would be silently ignored, so it is an error."""
    used = frozen_banks_of(data)
    if not used:
        return
    default = _flat(_default_env())
    env = _flat(data["env"])
    explicit = {k[4:] for k in (explicit or ()) if k.startswith("env.")}

    def set_by_user(key):
        return key in explicit or (key in default and env.get(key) != default[key])

    points = data["protocol"]["points"] if data.get("protocol") is not None else None
    for where, name in used:
        recipe = banks.RECIPES[name]
        for key, rkey in _RECIPE_KEYS.items():
            fixed = recipe.get(rkey, False if rkey == "book_random" else None)
            if set_by_user(key) and env[key] != fixed:
                hint = _sweep_hint(key, env[key], points)
                raise BookRLError(
                    f"env.{key}={show(env[key])} conflicts with frozen bank '{name}' ({where}), "
                    f"which fixes {rkey}={show(fixed)}; {hint}"
                )
        for key in env:
            drawn = any(key == d or key.startswith(d + ".") for d in _DRAWN_FROM)
            if drawn and key in default and env[key] != default[key]:
                raise BookRLError(
                    f"env.{key}={show(env[key])} conflicts with frozen bank '{name}' ({where}), "
                    f"drawn with env.{key}={show(default[key])} (conf/env/default.yaml); "
                    f"use eval.bank=sampled to draw conditions from other ranges"
                )


def _sweep_hint(key: str, value, points) -> str:
    rkey = _RECIPE_KEYS[key]
    match = [
        n
        for n, r in banks.RECIPES.items()
        if r.get(rkey, False) == value
        and all(
            r.get(k2, False) == banks.RECIPES["controller_3mm"].get(k2, False)
            for k2 in ("clearance_mm", "perturbation_scale", "book_random")
            if k2 != rkey
        )
    ]
    if points is not None:
        return "protocols evaluate each point on its own bank; drop the override"
    if match:
        return f"use eval.bank={match[0]} (the bank with that value) or eval.bank=sampled"
    return "use eval.bank=sampled to draw conditions with that value"
