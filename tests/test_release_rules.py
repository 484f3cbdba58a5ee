"""The two release rules of the default controller (env.control.release_at_rest, env.control.release_ceiling) on
bank rows where the nominal, without them, releases and then cannot seat the book (`incomplete_seating`)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import make_cfg

# rows of controller_3mm that the nominal leaves incomplete without the rules (measured on avx2 and reproduced
# by this test's first assertion on every machine): row 103 needs the release at rest, row 1 the ceiling as well
ROWS = [1, 103]
WITHOUT = ["env.control.release_at_rest=false", "env.control.release_ceiling.enabled=false"]


def _outcomes(*overrides):
    from bookrl.banks import load
    from bookrl.episodes import run_config, run_controller
    from bookrl.scenario import take

    cfg = make_cfg("+experiment=nominal", "eval.bank=controller_3mm", *overrides)
    bank, _ = load("controller_3mm", cfg.env, 7)
    res = run_controller(run_config(cfg, "nominal", None), take(bank, np.array(ROWS)), len(ROWS), mode="nominal")
    return [r["failure_mode"] for r in res], [r["released_stuck"] for r in res]


@pytest.mark.slow
def test_the_release_at_rest_and_the_ceiling_seat_books_the_nominal_leaves_incomplete_without_them():
    from bookrl.control.pipeline import RELEASED_BY_CEILING

    assert _outcomes(*WITHOUT)[0] == ["incomplete_seating", "incomplete_seating"]
    assert _outcomes("env.control.release_ceiling.enabled=false")[0] == ["incomplete_seating", "success"]
    modes, by_rule = _outcomes()
    assert modes == ["success", "success"]
    assert by_rule[0] == RELEASED_BY_CEILING  # row 1: the ceiling made its release
