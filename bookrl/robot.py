"""Robot description as data: the `conf/robot/*.yaml` group turned into a typed spec."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import List

import numpy as np

from bookrl.config_fields import MISSING
from bookrl.errors import require

REPO_ROOT = Path(__file__).resolve().parent.parent
KNOWN_ROBOTS = ("panda", "xarm7")


@dataclass
class RobotConfig:
    """The robot group's node (conf/robot/*.yaml; bookrl.config_schema): set by every robot file, read by robot_from_cfg."""

    name: str = MISSING
    urdf: str = MISSING
    base_position: List[float] = MISSING
    tcp_link: str = MISSING
    arm_joints: List[str] = MISSING
    finger_joints: List[str] = MISSING
    finger_max_m: float = MISSING
    fingertip_ahead_m: float = MISSING
    finger_force_n: float = MISSING
    joint_lower: List[float] = MISSING
    joint_upper: List[float] = MISSING
    joint_max_velocity: List[float] = MISSING
    joint_max_force: List[float] = MISSING
    tcp_up_axis: str = MISSING
    ready_q: List[float] = MISSING


@dataclass(frozen=True)
class RobotSpec:
    name: str
    urdf_path: str
    base_position: tuple
    tcp_link: str
    arm_joints: tuple
    finger_joints: tuple
    finger_max_m: float
    finger_force_n: float
    fingertip_ahead_m: float  # the fingers end this far ahead of the TCP along the approach axis (m)
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    joint_max_velocity: np.ndarray
    joint_max_force: np.ndarray
    ready_q: np.ndarray
    tcp_up_axis: str = "+x"

    @property
    def dof(self) -> int:
        return len(self.arm_joints)


def resolve_urdf(ref: str) -> str:
    """`pybullet_data:rel/path.urdf` -> file shipped with pybullet; otherwise repo-relative."""
    if ref.startswith("pybullet_data:"):
        import pybullet_data

        path = os.path.join(pybullet_data.getDataPath(), ref.split(":", 1)[1])
    else:
        path = str(REPO_ROOT / ref)
    require(os.path.isfile(path), f"robot urdf '{ref}' not found (resolved to {os.path.relpath(path)})")
    return path


def collision_only_urdf(path: str) -> str:
    """A copy of the URDF without <visual> elements (cached under outputs/cache).

    PyBullet loads visual meshes even in DIRECT mode: the Panda's cost 63 MB per client (measured),
    so 256 scenes with visuals need ~23 GB; without them ~33 MB per scene. Only rendering needs them.
    """
    import hashlib
    import re

    text = Path(path).read_text()
    stripped = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    base = os.path.dirname(os.path.abspath(path))
    stripped = stripped.replace("package://", base + "/")
    stripped = re.sub(r'filename="(?!/)([^"]+)"', lambda m: f'filename="{os.path.join(base, m.group(1))}"', stripped)
    digest = hashlib.sha1(stripped.encode()).hexdigest()[:12]
    out = REPO_ROOT / "outputs" / "cache" / "urdf" / f"{Path(path).stem}_collision_{digest}.urdf"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(stripped)
        os.replace(tmp, out)
    return str(out)


def robot_from_cfg(cfg) -> RobotSpec:
    name = str(cfg.name)
    require(name in KNOWN_ROBOTS, f"unknown robot '{name}'; allowed: {', '.join(KNOWN_ROBOTS)}")
    arr = lambda key: np.asarray(list(cfg[key]), dtype=np.float64)  # noqa: E731
    spec = RobotSpec(
        name=name,
        urdf_path=resolve_urdf(str(cfg.urdf)),
        base_position=tuple(float(v) for v in cfg.base_position),
        tcp_link=str(cfg.tcp_link),
        arm_joints=tuple(cfg.arm_joints),
        finger_joints=tuple(cfg.finger_joints),
        finger_max_m=float(cfg.finger_max_m),
        finger_force_n=float(cfg.finger_force_n),
        fingertip_ahead_m=float(cfg.fingertip_ahead_m),
        joint_lower=arr("joint_lower"),
        joint_upper=arr("joint_upper"),
        joint_max_velocity=arr("joint_max_velocity"),
        joint_max_force=arr("joint_max_force"),
        ready_q=arr("ready_q"),
        tcp_up_axis=str(cfg.get("tcp_up_axis", "+x")),
    )
    for key in ("joint_lower", "joint_upper", "joint_max_velocity", "joint_max_force", "ready_q"):
        require(len(getattr(spec, key)) == spec.dof, f"robot.{key} has {len(getattr(spec, key))} values; need {spec.dof}")
    require(spec.tcp_up_axis in ("+x", "-x"), f"robot.tcp_up_axis '{spec.tcp_up_axis}'; allowed: +x, -x")
    return spec


def tool_rotation(spec: RobotSpec) -> np.ndarray:
    """World orientation of the TCP in the insertion pose: approach (z) = world +x, `tcp_up_axis` = world +z."""
    up = 1.0 if spec.tcp_up_axis == "+x" else -1.0
    # columns: TCP x, y, z axes in the world
    return np.array([[0.0, 0.0, up], [0.0, -up, 0.0], [1.0, 0.0, 0.0]]).T.copy()
