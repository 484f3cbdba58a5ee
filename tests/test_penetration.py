"""The task's verdict refuses a success bought by sinking the book into the shelf (bookrl.task.verdict):
a seated book whose episode's deepest lateral overlap went beyond env.success.max_overlap_mm is `penetrated`,
the paper's criteria alone still count it as success_paper; null keeps the paper's verdict alone."""

import numpy as np
import pytest

from bookrl.config_schema import validate
from bookrl.errors import BookRLError
from bookrl.factory import make_task
from bookrl.scenario import sample_scenarios
from bookrl.task.phase import PHASE_POST
from bookrl.task.success import FAILURE_MODES
from tests.conftest import make_cfg

SMALL = ["+experiment=nominal", "env.num_envs=3", "env.num_workers=0"]


def _seat_with_overlap(task, overlaps_mm):
    """Every scene's book seated in its true slot and released, with its episode's deepest lateral overlap placed at
    overlaps_mm; the verdict's hold steps run on that state. Returns the last step's info."""
    task.reset(None, sample_scenarios(task.cfg, 7, task.n, 0.005, 0.0, "broad", 7))
    task.ctrl.phase[:] = PHASE_POST
    size = task.book_size
    x = task.slot_origin[:, 0] + task.seat_depth - size[:, 0] / 2
    task.state[:, task.L.book_pos] = np.stack([x, task.slot_origin[:, 1], task.slot_origin[:, 2] + size[:, 2] / 2], 1)
    task.state[:, task.L.book_quat] = (0.0, 0.0, 0.0, 1.0)
    task._kinematics()
    task.prev_book_pos[:] = task.true_state.book_pos  # no speed fault from the teleport
    contact = task.state[:, task.L.contact]
    contact[:, 0] = np.asarray(overlaps_mm) / 1000.0
    task.state[:, task.L.contact] = contact
    for _ in range(task.thresholds.hold_updates):
        _, reward, terms, term, _, info = task._outcome(np.zeros((task.n, 6)))
    return info, term, terms


def test_a_seated_book_that_sank_beyond_the_bound_is_penetrated_not_a_success():
    task = make_task(make_cfg(*SMALL))
    try:
        assert task.thresholds.max_overlap_mm == 0.5  # the default bound
        info, term, terms = _seat_with_overlap(task, [0.2, 0.5, 0.8])
        assert info["success_paper"].tolist() == [True, True, True]  # the paper's criteria hold everywhere
        assert info["success"].tolist() == [True, True, False]  # the bound is inclusive
        assert [FAILURE_MODES[m] for m in info["failure_mode"]] == ["success", "success", "penetrated"]
        assert term.tolist() == [True, True, True]  # fixed neighbours: the episode ends at the paper's verdict
        assert terms["success"].tolist() == [100.0, 100.0, 0.0]  # the bonus pays for the task's verdict only
    finally:
        task.close()


def test_without_a_bound_the_task_verdict_is_the_papers():
    task = make_task(make_cfg(*SMALL, "env.success.max_overlap_mm=null"))
    try:
        info, _, _ = _seat_with_overlap(task, [0.2, 0.5, 5.0])
        assert info["success"].tolist() == info["success_paper"].tolist() == [True, True, True]
    finally:
        task.close()


def test_penetration_outranks_every_failure_but_a_physics_fault():
    from bookrl.task.success import MODE_INDEX, classify

    one, zero = np.ones(1, bool), np.zeros(1, bool)
    flags = {"rear_inside": zero, "lead_deep": zero}

    def mode(fault=zero, drop=zero, lost=zero, released=zero, pen=one):
        return FAILURE_MODES[int(classify(zero, fault, drop, lost, released, np.zeros(1), flags, 0.09, zero, pen)[0])]

    assert mode() == "penetrated" and mode(drop=one) == "penetrated" and mode(lost=one) == "penetrated"
    assert mode(fault=one) == "physics_fault"
    assert mode(pen=zero) == "stalled"
    assert MODE_INDEX["penetrated"] == len(FAILURE_MODES) - 1  # appended: earlier results keep their indices


def test_overlap_growth_is_penalised_at_its_weight():
    task = make_task(make_cfg(*SMALL, "env.reward.overlap_per_mm=2.0"))
    try:
        _, _, terms = _seat_with_overlap(task, [0.0, 0.25, 1.0])
        # the hold steps after the first see no growth; the first step of the placed overlap is penalised once
        assert terms["overlap"].tolist() == [0.0, 0.0, 0.0]
        task.state[:, task.L.contact.start] += 0.0001  # every book 0.1 mm deeper
        _, _, terms, _, _, _ = task._outcome(np.zeros((task.n, 6)))
        np.testing.assert_allclose(terms["overlap"], -0.2, rtol=1e-9)
    finally:
        task.close()


def test_the_bound_needs_the_contact_measurement_and_is_positive():
    with pytest.raises(BookRLError, match=r"^env.success.max_overlap_mm=0.5 with env.contact.metrics=false not allowed"):
        validate(make_cfg("env.contact.metrics=false"), frozen_bank=False)
    with pytest.raises(BookRLError, match=r"^env.success.max_overlap_mm=-1"):
        validate(make_cfg("env.success.max_overlap_mm=-1"), frozen_bank=False)
    validate(make_cfg("env.contact.metrics=false", "env.success.max_overlap_mm=null"), frozen_bank=False)


def test_training_keeps_the_contact_measurement_that_the_verdict_needs():
    task = make_task(make_cfg(*SMALL), contact_metrics=False)
    try:
        assert task.cfg.contact.metrics  # the bound judges overlap: the measurement stays on
    finally:
        task.close()
    task = make_task(make_cfg(*SMALL, "env.success.max_overlap_mm=null"), contact_metrics=False)
    try:
        assert task.cfg.contact.metrics  # the overlap reward needs it too
    finally:
        task.close()
    task = make_task(make_cfg(*SMALL, "env.success.max_overlap_mm=null", "env.reward.overlap_per_mm=0"), contact_metrics=False)
    try:
        assert not task.cfg.contact.metrics  # the paper's verdict and reward alone: training does without it
    finally:
        task.close()
