"""Success verdict at the boundary of each of the seven criteria (SPEC)."""

import numpy as np
import pytest

from bookrl.task.slot_frame import TaskState
from bookrl.task.success import CRITERIA, FAILURE_MODES, SuccessThresholds, classify, evaluate_success
from tests.conftest import make_cfg

TH = SuccessThresholds.from_cfg(make_cfg().env.success)
SLOT_DEPTH, SLOT_WIDTH, BOOK_DEPTH, BOOK_THICK = 0.200, 0.037, 0.156, 0.034


def seated(**change):
    """A single seated book, with any quantity overridden."""
    v = dict(lead_depth=0.165, lateral=0.0, vertical=0.0, yaw=0.0, upright=1.0)
    v.update(change)
    half_y = BOOK_THICK / 2
    lead = v["lead_depth"]
    s = TaskState(
        lead_depth=np.array([lead]),
        rear_depth=np.array([v.get("rear_depth", lead - BOOK_DEPTH)]),
        lateral=np.array([v["lateral"]]),
        vertical=np.array([v["vertical"]]),
        yaw=np.array([v["yaw"]]),
        pitch=np.zeros(1),
        upright=np.array([v["upright"]]),
        y_min=np.array([v["lateral"] - half_y]),
        y_max=np.array([v["lateral"] + half_y]),
        book_pos=np.zeros((1, 3)),
        book_rot=np.eye(3)[None],
        tcp_pos=np.zeros((1, 3)),
        tcp_rot=np.eye(3)[None],
    )
    return s


def check(s, released=True):
    return evaluate_success(s, np.array([released]), np.array([SLOT_WIDTH]), np.array([SLOT_DEPTH]), TH)


def flags(s, released=True):
    return check(s, released).flags


def test_seated_released_book_meets_every_criterion():
    f = flags(seated())
    assert all(f[k][0] for k in CRITERIA) and f["all"][0]


def test_book_not_released_is_not_a_success():
    assert not flags(seated(), released=False)["all"][0]


EPS = 1e-6
half_free = (SLOT_WIDTH - BOOK_THICK) / 2 + TH.lateral_tolerance_m
BOUNDARIES = [
    # criterion, value just inside, value just outside
    ("rear_inside", dict(rear_depth=-TH.rear_outside_max_m + EPS), dict(rear_depth=-TH.rear_outside_max_m - EPS)),
    (
        "lead_deep",
        dict(lead_depth=SLOT_DEPTH - TH.lead_from_back_max_m + EPS, rear_depth=0.0),
        dict(lead_depth=SLOT_DEPTH - TH.lead_from_back_max_m - EPS, rear_depth=0.0),
    ),
    ("lateral_inside", dict(lateral=half_free - EPS), dict(lateral=half_free + EPS)),
    ("vertical_ok", dict(vertical=TH.vertical_max_m - EPS), dict(vertical=TH.vertical_max_m + EPS)),
    ("yaw_ok", dict(yaw=np.radians(TH.yaw_max_deg) - EPS), dict(yaw=-np.radians(TH.yaw_max_deg) - EPS)),
    ("upright_ok", dict(upright=TH.upright_min_dot + EPS), dict(upright=TH.upright_min_dot - EPS)),
]


@pytest.mark.parametrize("criterion,inside,outside", BOUNDARIES, ids=[b[0] for b in BOUNDARIES])
def test_each_criterion_flips_at_its_threshold_and_alone(criterion, inside, outside):
    fin, fout = flags(seated(**inside)), flags(seated(**outside))
    assert fin[criterion][0] and fin["all"][0]
    assert not fout[criterion][0] and not fout["all"][0]
    others = [k for k in CRITERIA if k != criterion]
    assert all(fout[k][0] for k in others), "only the probed criterion may fail"


def test_failure_mode_is_the_first_that_applies_in_priority_order():
    f = flags(seated(lead_depth=0.10))
    one = np.array([True])
    zero = np.array([False])

    def mode(**kw):
        args = [kw.get(k, zero) for k in ("s", "fault", "drop", "lost")]
        return FAILURE_MODES[
            classify(*args, kw.get("rel", one), kw.get("rd", np.array([0.12])), f, TH.insufficient_depth_release_m)[0]
        ]

    assert mode(fault=one, drop=one) == "physics_fault"
    assert mode(drop=one) == "dropped"
    assert mode(lost=one) == "grasp_lost"
    assert mode(rel=zero) == "stalled"
    assert mode(rd=np.array([0.05])) == "insufficient_depth"
    assert mode() == "incomplete_seating"
    assert mode(s=one) == "success"


def test_success_reports_the_number_behind_each_criterion():
    """A book 2 mm off-centre, 3 deg yawed, 5 mm high: the values are those numbers, in the verdict's units."""
    v = check(seated(lateral=0.002, yaw=np.radians(3.0), vertical=0.005)).values
    np.testing.assert_allclose(v["yaw_deg"], [3.0])
    np.testing.assert_allclose(v["vertical_m"], [0.005])
    np.testing.assert_allclose(v["lateral_margin_m"], [half_free - 0.002])  # distance left to the containment limit
    np.testing.assert_allclose(v["lead_from_back_m"], [SLOT_DEPTH - 0.165])
    assert set(v) == {"rear_depth_m", "lead_from_back_m", "lateral_margin_m", "vertical_m", "yaw_deg", "upright_dot"}
