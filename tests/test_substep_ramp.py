"""Facts about env.control.drive.substep_ramp (bookrl/sim/robot_body.py): off (the default, the paper's simulation)
the servo target jumps at each control step and the arm lunges at the step's start; on, the target moves linearly
over the step's substeps and the arm advances evenly, as the xArm's Servo/velocity layer executes a 20 Hz target.
A reset starts the ramp from the reset joints, so outcomes stay free of history."""

import numpy as np

from bookrl.control.release import GRIP_HOLD
from bookrl.factory import make_task
from bookrl.scenario import sample_scenarios, take
from tests.conftest import make_cfg, run_to_end

XARM_20HZ = ["+experiment=nominal", "robot=xarm7", "env.control_hz=20", "env.num_workers=0"]
JOINT_STEP_RAD = 0.01  # each joint's target advances this much per control step


def _substep_advance(ramp: bool) -> tuple[np.ndarray, int]:
    """The first joint's advance in each substep of three control steps ((3 * substeps,), in units of the per-step
    target advance, from a scene at rest), and the substeps per step. Measured on the soft model's servo (120 Hz, 6
    substeps, the vendor torque limits), where the lunge was found."""
    soft = ("env=soft", "env.success.max_overlap_mm=null")
    task = make_task(make_cfg(*soft, *XARM_20HZ, "env.num_envs=1", f"env.control.drive.substep_ramp={ramp}"))
    try:
        task.reset(None, sample_scenarios(task.cfg, 11, 1, 0.003, 1.0, "broad", task.robot.dof))
        scene = task.pool.local.scenes[0]
        body, c = scene.robot_body, scene.c
        n = task.n_sub
        read = lambda: np.array([s[0] for s in c.getJointStates(body.body, body.arm_idx)])  # noqa: E731
        q = [read()]
        target = q[0]
        for _ in range(3):
            target = target + JOINT_STEP_RAD
            torques = body.command(target, GRIP_HOLD)
            for k in range(n):  # Scene.step's loop, read after every substep
                body.servo_substep(k, n)
                body.apply(torques)
                c.stepSimulation()
                q.append(read())
        return np.diff(np.array(q)[:, 0]) / JOINT_STEP_RAD, n
    finally:
        task.close()


def test_the_ramp_is_off_by_default_and_under_deployment_margin():
    assert make_cfg().env.control.drive.substep_ramp is False
    assert make_cfg("+experiment=deployment_margin").env.control.drive.substep_ramp is False


def test_without_the_ramp_the_arm_lunges_at_each_step_and_with_it_advances_evenly():
    jump, n = _substep_advance(False)
    ramp, _ = _substep_advance(True)
    assert n == 6  # 120 Hz physics, 20 Hz control
    last_jump, last_ramp = jump[-n:], ramp[-n:]  # the third step: the motion is steady
    assert last_jump[0] > 2.0 / n and last_jump[-1] < 0.5 / n, last_jump  # most of the step in its first substeps
    np.testing.assert_allclose(last_ramp, 1.0 / n, rtol=0.1)  # each substep a sixth of the step
    # both follow the same targets; the ramp's target arrives over the step, so its arm trails by under half a step
    assert 0.0 < jump.sum() - ramp.sum() < 0.5, (jump.sum(), ramp.sum())


def test_with_the_ramp_a_bank_row_gives_the_same_outcome_after_other_episodes():
    cfg = make_cfg(*XARM_20HZ, "env.num_envs=2", "env.control.drive.substep_ramp=true")
    rows = sample_scenarios(cfg.env, 5, 3, 0.003, 1.0, "broad", 7)
    a = make_task(cfg.copy(), num_envs=1, mode="nominal")
    try:
        ref_modes, ref_steps, ref_err = run_to_end(a, take(rows, [0]), max_steps=80)
    finally:
        a.close()
    b = make_task(cfg, mode="nominal")
    try:
        run_to_end(b, take(rows, [1, 2]), max_steps=30)  # the servo's last targets are those of other episodes
        modes, steps, err = run_to_end(b, take(rows, [1, 0]), max_steps=80)
    finally:
        b.close()
    assert modes[1] == ref_modes[0] and steps[1] == ref_steps[0]
    for k in ref_err:
        np.testing.assert_array_equal(err[k][1], ref_err[k][0])
