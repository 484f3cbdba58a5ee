"""A policy's identity is its content, and a checkpoint's configuration binds where its policy runs.

Content: a checkpoint records the hash of its values and every load recomputes it, wherever the file lies and
whatever its name; a legacy checkpoint without one is refused with the command that seals it. Binding: evaluation
(and rollout, protocols, export) refuse a checkpoint on another robot, rate, action unit or nominal, in one line
naming the key, unless `transfer=[key]` asks for it; a checkpoint given where no policy is loaded is an error.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from bookrl import checkpoint as ckpt
from bookrl.binding import check_binding
from bookrl.errors import BookRLError
from tests.conftest import make_cfg

REPO = Path(__file__).resolve().parents[1]
RESIDUAL = REPO / "policies" / "residual_quick_s0.pt"
DEPLOY = REPO / "policies" / "deployment_xarm7_f508k.pt"
MARGIN = REPO / "policies" / "deployment_margin_xarm7_ft508k.pt"


def one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


def test_a_copy_under_another_name_is_the_same_policy(tmp_path):
    copy = tmp_path / "renamed.pt"
    shutil.copy(RESIDUAL, copy)
    assert ckpt.identity(ckpt.load(copy)) == ckpt.identity(ckpt.load(RESIDUAL))


def test_a_changed_value_in_an_unlisted_copy_is_refused(tmp_path):
    data = torch.load(RESIDUAL, map_location="cpu", weights_only=False)
    key = next(iter(data["actor"]))
    data["actor"][key] = data["actor"][key].clone()
    data["actor"][key].view(-1)[0] += 1e-6  # one weight, slightly: the recorded hash is kept as it was
    changed = tmp_path / "changed.pt"
    torch.save(data, changed)
    with pytest.raises(BookRLError, match="content hashes to .* it records .* changed or damaged") as err:
        ckpt.load(changed)
    one_line(err)


def test_a_flipped_byte_anywhere_is_refused_in_one_line(tmp_path):
    raw = bytearray(RESIDUAL.read_bytes())
    for where in (len(raw) // 3, len(raw) // 2, 2 * len(raw) // 3):
        bad = tmp_path / f"flip_{where}.pt"
        copy = bytearray(raw)
        copy[where] ^= 0x01
        bad.write_bytes(bytes(copy))
        with pytest.raises(BookRLError) as err:
            ckpt.load(bad)
        assert "corrupt" in one_line(err) or "changed or damaged" in one_line(err)


def test_the_hash_does_not_depend_on_the_serialisation(tmp_path):
    data = ckpt.load(RESIDUAL)
    again = ckpt.save(tmp_path / "again.pt", data)
    assert ckpt.identity(ckpt.load(again)) == ckpt.identity(data) == ckpt.content_hash(data)


@pytest.mark.slow
def test_a_legacy_checkpoint_is_refused_until_sealed_and_sealing_keeps_its_values(tmp_path):
    data = ckpt.load(RESIDUAL)
    legacy = {k: v for k, v in data.items() if k != ckpt.HASH_KEY}
    legacy["format"] = ckpt.LEGACY_FORMATS[0]
    old = tmp_path / "old.pt"
    torch.save(legacy, old)
    with pytest.raises(BookRLError, match=r"has no content hash .* python tools/seal_checkpoint.py") as err:
        ckpt.load(old)
    one_line(err)
    tool = [sys.executable, str(REPO / "tools" / "seal_checkpoint.py"), str(old)]
    done = subprocess.run(tool, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "sealed" in done.stdout, done.stderr
    assert ckpt.identity(ckpt.load(old)) == ckpt.identity(data)  # the same values, so the same policy
    again = subprocess.run(tool, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "already sealed" in again.stdout


def test_a_checkpoint_without_its_actor_is_one_line(tmp_path):
    data = ckpt.load(RESIDUAL)
    data.pop("actor")
    bad = ckpt.save(tmp_path / "noactor.pt", data)
    with pytest.raises(BookRLError, match="has no actor; it was not written by bookrl.train") as err:
        ckpt.load(bad)
    one_line(err)


def test_every_checkpoint_git_holds_is_sealed():
    held = sorted(REPO.glob("policies/*.pt")) + sorted(REPO.glob("runs/*/last.pt"))
    assert held
    for path in held:
        ckpt.load(path)  # raises on a legacy format or a content mismatch


# ------------------------------------------------------------------ binding


def test_the_xarm7_policy_on_the_panda_is_refused_naming_the_robot():
    with pytest.raises(BookRLError, match=r"trained with robot.name=xarm7, not panda; it runs with robot=xarm7") as err:
        check_binding(ckpt.load(DEPLOY), DEPLOY, make_cfg("+experiment=residual"))
    one_line(err)


def test_the_rate_is_bound_too():
    cfg = make_cfg("+experiment=deployment", "env.control_hz=60")
    with pytest.raises(BookRLError, match=r"env.control_hz=20, not 60"):
        check_binding(ckpt.load(DEPLOY), DEPLOY, cfg)


def test_a_deliberate_transfer_names_its_keys_and_is_recorded():
    cfg = make_cfg("+experiment=residual", "transfer=[robot.name,env.control_hz]")
    moved = check_binding(ckpt.load(DEPLOY), DEPLOY, cfg)
    assert moved == {
        "robot.name": {"trained": "xarm7", "used": "panda"},
        "env.control_hz": {"trained": 20, "used": 60},
    }
    with pytest.raises(BookRLError, match="'robot' is not a bound key; allowed: robot.name"):
        check_binding(ckpt.load(DEPLOY), DEPLOY, make_cfg("+experiment=residual", "transfer=[robot]"))


def test_the_margin_policy_needs_its_settle_time_and_hover_and_the_deployment_policy_may_have_them():
    with pytest.raises(BookRLError, match=r"env.grasp.settle_s=0.25, not 0; it runs with at least"):
        check_binding(ckpt.load(MARGIN), MARGIN, make_cfg("+experiment=deployment"))
    assert check_binding(ckpt.load(MARGIN), MARGIN, make_cfg("+experiment=deployment_margin")) == {}
    assert check_binding(ckpt.load(DEPLOY), DEPLOY, make_cfg("+experiment=deployment_margin")) == {}


def test_a_residual_is_bound_to_its_nominal():
    cfg = make_cfg("+experiment=residual", "nominal.gain=0.4")
    with pytest.raises(BookRLError, match=r"trained with nominal=\{.*gain: 0.5.*\}, not \{.*gain: 0.4"):
        check_binding(ckpt.load(RESIDUAL), RESIDUAL, cfg)


def test_the_shipped_policies_pass_their_own_experiment():
    assert check_binding(ckpt.load(RESIDUAL), RESIDUAL, make_cfg("+experiment=residual")) == {}
    assert check_binding(ckpt.load(DEPLOY), DEPLOY, make_cfg("+experiment=deployment")) == {}


def test_a_checkpoint_given_to_the_nominal_is_an_error():
    from bookrl.episodes import policy_checkpoint

    with pytest.raises(BookRLError, match=r"controller 'nominal' loads no policy") as err:
        policy_checkpoint(make_cfg("+experiment=nominal", f"checkpoint={RESIDUAL}"))
    one_line(err)
    with pytest.raises(BookRLError, match=r"eval.policy=zero loads no policy"):
        policy_checkpoint(make_cfg("+experiment=residual", "eval.policy=zero", f"checkpoint={RESIDUAL}"))


def test_a_protocol_refuses_a_bound_mismatch_before_its_first_run():
    from bookrl.protocols.runs import plan_runs

    cfg = make_cfg("+experiment=residual", "env.observation.book_pose=from_tcp")
    runs = [{"controller": "nominal"}, {"controller": "residual", "checkpoints": [str(DEPLOY)]}]
    with pytest.raises(BookRLError, match="trained with robot.name=xarm7, not panda"):
        plan_runs(runs, "from_tcp", cfg=cfg)
