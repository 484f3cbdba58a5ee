"""Facts about resuming a run: only the listed keys may change, the recorded configuration is kept, and the logs
of a run killed after its last checkpoint hold every step once after the resume."""

from __future__ import annotations

import csv

import pytest
from omegaconf import OmegaConf

from bookrl import checkpoint as ckpt
from bookrl.errors import BookRLError
from bookrl.resume import RESUMABLE, resumed_config, trim_scalar_logs
from tests.conftest import make_cfg

TINY = ["train=tiny", "env.num_workers=0", "logger=csv"]


def recorded(*overrides) -> dict:
    return {"config": OmegaConf.to_container(make_cfg("+experiment=residual", *TINY, *overrides), resolve=True)}


@pytest.mark.parametrize(
    "override, key",
    [
        ("robot=xarm7", "robot.name"),
        ("env.control_hz=20", "env.control_hz"),
        ("env.clearance_mm=2", "env.clearance_mm"),
        ("seed=1", "seed"),
        ("train.lr=0.001", "train.lr"),
    ],
)
def test_a_resume_that_changes_the_experiment_is_refused_naming_the_key(override, key):
    state = recorded()
    with pytest.raises(BookRLError, match=rf"resume: {key.replace('.', '[.]')}=.* differs from the run's recorded") as err:
        resumed_config(make_cfg("+experiment=residual", *TINY, override), state, "last.pt")
    assert "\n" not in str(err.value)


def test_more_frames_and_another_logging_cadence_are_allowed_and_the_record_keeps_the_rest():
    state = recorded()
    cfg = make_cfg(
        "+experiment=residual", *TINY, "train.total_frames=4096", "train.log_every_batches=3", "eval.n=5", "env.num_workers=2"
    )
    record = resumed_config(cfg, state, "last.pt")
    assert record["train"]["total_frames"] == 4096 and record["train"]["log_every_batches"] == 3
    assert record["env"]["num_workers"] == 2
    assert record["eval"] == state["config"]["eval"]  # another command's settings: the run's record is kept
    assert {k: v for k, v in record.items() if k not in ("train", "env")} == {
        k: v for k, v in state["config"].items() if k not in ("train", "env")
    }
    assert "train.total_frames" in RESUMABLE


def test_a_key_the_record_lacks_is_taken_from_the_current_config_with_a_note(capsys):
    state = recorded()
    del state["config"]["env"]["control"]["release_at_rest"]
    record = resumed_config(make_cfg("+experiment=residual", *TINY), state, "last.pt")
    assert record["env"]["control"]["release_at_rest"] is True
    assert "env.control.release_at_rest (added since)" in capsys.readouterr().err


def test_trimming_drops_the_rows_after_the_checkpoint_only(tmp_path):
    scalars = tmp_path / "logs" / "scalars" / "ppo"
    scalars.mkdir(parents=True)
    f = scalars / "loss.csv"
    f.write_text("256,0.1\n512,0.2\n768,0.3\n1024,0.4\n")
    (scalars / "kept.csv").write_text("256,1\n512,2\n")
    assert trim_scalar_logs(tmp_path / "logs", 512) == 2
    assert f.read_text() == "256,0.1\n512,0.2\n"
    assert (scalars / "kept.csv").read_text() == "256,1\n512,2\n"


@pytest.mark.slow
def test_a_run_killed_after_its_checkpoint_logs_each_step_once_after_the_resume(tmp_path):
    from bookrl.training import train

    run = tmp_path / "run"
    train(make_cfg("+experiment=residual", *TINY, "train.total_frames=512"), run)
    loss = run / "logs" / "scalars" / "ppo" / "loss_objective.csv"
    with open(loss, "a") as fh:  # what a kill leaves: steps logged after the last checkpoint (512)
        fh.write("768,9.9\n")
    train(make_cfg("+experiment=residual", *TINY, "train.total_frames=1024"), run)
    steps = [int(row[0]) for row in csv.reader(open(loss))]
    assert steps == sorted(set(steps)) and steps[-1] == 1024 and 768 in steps
    assert "9.9" not in loss.read_text()
    data = ckpt.load(run / "checkpoints" / "last.pt")
    assert data["frames"] == 1024 and data["config"]["train"]["total_frames"] == 1024
