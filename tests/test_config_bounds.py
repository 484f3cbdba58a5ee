"""A drawn book has a size and a mass, and an action unit is a step an arm can be sent: the config refuses zero-size
or zero-density book ranges and action units or leads past the runtime's own bounds, in one line naming the key."""

from __future__ import annotations

import pytest

from bookrl.config_schema import validate
from bookrl.control.fusion import MAX_UNIT_DEG, MAX_UNIT_M
from bookrl.errors import BookRLError
from tests.conftest import make_cfg


@pytest.mark.parametrize(
    "override, want",
    [
        (
            "env.book.ranges.thickness_m=[0,0.02]",
            "thickness_m=[0.0, 0.02] not allowed; must be a range [low, high] with 0 < low <= high",
        ),
        ("env.book.ranges.density_kg_m3=[0,500]", "env.book.ranges.density_kg_m3=[0.0, 500.0] not allowed; must be a range"),
        ("env.shelf.neighbour_thickness_m=[0,0.02]", "env.shelf.neighbour_thickness_m=[0.0, 0.02] not allowed"),
        ("env.control.unit_m=[1.0,0.001,0.0015]", f"must be 3 per-step limits x, y, z in (0, {MAX_UNIT_M:g}] m"),
        ("env.control.unit_deg=[45,0.3]", f"must be 2 per-step limits yaw, pitch in (0, {MAX_UNIT_DEG:g}] deg"),
        ("env.control.max_lead_m=2", f"env.control.max_lead_m=2 not allowed; allowed: 0 < value <= {MAX_UNIT_M:g}"),
    ],
)
def test_a_bound_past_what_is_physical_is_one_line(override, want):
    with pytest.raises(BookRLError) as err:
        validate(make_cfg("+experiment=nominal", "eval.bank=sampled", override), frozen_bank=False)
    assert want in str(err.value) and "\n" not in str(err.value)


def test_the_defaults_and_the_deployment_conditions_are_within_them():
    for experiment in ("residual", "deployment", "deployment_margin"):
        validate(make_cfg(f"+experiment={experiment}"), frozen_bank=False)


def test_an_interpolation_to_nowhere_is_one_line():
    with pytest.raises(BookRLError, match=r"^config does not resolve: Interpolation key 'nothing.here' not found$"):
        validate(make_cfg("+experiment=nominal", "eval.n=${nothing.here}"))
