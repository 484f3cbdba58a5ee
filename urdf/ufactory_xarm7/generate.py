#!/usr/bin/env python
"""Write ``xarm7.urdf`` and ``finger_pad.obj`` from ``xarm7_params.yaml`` (see README.md in this folder).

    python urdf/ufactory_xarm7/generate.py             # (re)write both files beside this script
    python urdf/ufactory_xarm7/generate.py --out X     # write the URDF to X, the pad mesh beside it
    python urdf/ufactory_xarm7/generate.py --check     # exit 1 if the committed files differ from the output

Published numbers are written as they stand in the parameter file; geometry derived from them (shape
centres and sizes, bone lengths and angles) to 6 significant digits; inertia tensors as %.4e.
"""
import argparse
import itertools
import math
import sys
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
PARAMS = HERE / "xarm7_params.yaml"
URDF_NAME = "xarm7.urdf"

HEADER = """<?xml version="1.0"?>
<!-- UFactory xArm7 + parallel gripper, bookrl project (MIT). Written from the numeric facts in
     shared/facts/xarm7.md (vendor kinematics, masses, COMs); primitive geometry and estimated
     inertias are ours. See README.md in this folder. -->
"""
# The pad mesh: the box's 8 corners (x, y, z each low/high, in that nesting order) and its 6 outward quads.
OBJ_FACES = ((1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4))
OBJ_HEADER = (
    "# bookrl xArm7 gripper finger pad (collision only), in the finger link frame (m):\n"
    "# the box {sx:.3f} (x) x {sy:.3f} (y) x {sz:.3f} (z) with its inner face on y = {y0:g},"
    " spanning z = {z0:.3f} .. {z1:+.3f}.\n"
    "# Loaded by PyBullet as a convex hull (GJK contacts from the touching distance on); see README.md.\n")


# ---- number formats -------------------------------------------------------------------------------------

def num(x):
    """A published number, written as it stands in the parameter file (integral values without '.0')."""
    x = float(x)
    return str(int(x)) if x.is_integer() else repr(x)


def geo(x):
    """A derived length or angle: 6 significant digits, no '-0'."""
    return f"{round(x, 12) + 0.0:.6g}"


def vec(values, fmt=num):
    return " ".join(fmt(v) for v in values)


def origin(xyz, rpy, fmt=num):
    return f'<origin xyz="{vec(xyz, fmt)}" rpy="{vec(rpy, fmt)}"/>'


# ---- inertia estimates ----------------------------------------------------------------------------------

def cylinder_inertia(m, r, L, axis):
    """Solid cylinder about its centre, axis u in the link frame: I = I_perp E + (I_axis - I_perp) u u^T,
    which equals R diag(I_perp, I_perp, I_axis) R^T for any rotation R whose third column is u."""
    i_axis = m * r * r / 2.0
    i_perp = m * (3.0 * r * r + L * L) / 12.0
    n = math.sqrt(sum(a * a for a in axis))
    u = [a / n for a in axis]
    full = [[i_perp * (i == j) + (i_axis - i_perp) * u[i] * u[j] for j in range(3)] for i in range(3)]
    return full[0][0], full[0][1], full[0][2], full[1][1], full[1][2], full[2][2]


def box_inertia(m, size):
    a, b, c = size
    return m * (b * b + c * c) / 12.0, 0.0, 0.0, m * (a * a + c * c) / 12.0, 0.0, m * (a * a + b * b) / 12.0


def inertia_values(mass, model):
    (kind, p), = model.items()
    if kind == "cylinder":
        return cylinder_inertia(mass, p["r"], p["L"], p["axis"])
    if kind == "box":
        return box_inertia(mass, p["size"])
    if kind == "diagonal":
        return p["i"], 0.0, 0.0, p["i"], 0.0, p["i"]
    raise ValueError(f"unknown inertia model {kind!r}")


def inertia_tag(values):
    """Diagonal terms as %.4e; off-diagonal terms the same, or '0' where they vanish."""
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    parts = []
    for name, v in zip(names, values):
        text = "0" if name[1] != name[2] and abs(v) < 1e-12 else f"{v:.4e}"
        parts.append(f'{name}="{text}"')
    return f"<inertia {' '.join(parts)}/>"


# ---- shapes ---------------------------------------------------------------------------------------------

def shape_geometry(shape, bone_end):
    """(origin xyz, origin rpy, <geometry> content) of one primitive shape; see the parameter file."""
    if "cylinder" in shape:
        p = shape["cylinder"]
        z0, z1 = p["z"]
        return (0, 0, (z0 + z1) / 2), (0, 0, 0), f'<cylinder radius="{num(p["r"])}" length="{geo(z1 - z0)}"/>'
    if "sphere" in shape:
        return (0, 0, 0), (0, 0, 0), f'<sphere radius="{num(shape["sphere"]["r"])}"/>'
    if "bone" in shape:
        x, y, z = bone_end
        if z != 0:
            raise ValueError("a bone must lie in its link's xy plane")
        length = math.sqrt(x * x + y * y)
        rpy = (0, math.pi / 2, math.atan2(y, x))   # turn the cylinder's z axis onto (x, y, 0)
        return (x / 2, y / 2, 0), rpy, f'<cylinder radius="{num(shape["bone"]["r"])}" length="{geo(length)}"/>'
    if "box" in shape:
        ext = [shape["box"][k] for k in "xyz"]
        centre = [(lo + hi) / 2 for lo, hi in ext]
        return centre, (0, 0, 0), f'<box size="{vec([hi - lo for lo, hi in ext], geo)}"/>'
    raise ValueError(f"unknown shape {shape!r}")


def visual_lines(shape, bone_end, material):
    xyz, rpy, geom = shape_geometry(shape, bone_end)
    return ["    <visual>", f"      {origin(xyz, rpy, geo)}", f"      <geometry>{geom}</geometry>",
            f'      <material name="{material}"/>', "    </visual>"]


def collision_lines(shape, bone_end):
    if "collision_mesh" in shape:
        return ["    <collision>", f"      <!-- {shape['collision_comment']} -->",
                f"      {origin((0, 0, 0), (0, 0, 0))}",
                f'      <geometry><mesh filename="{shape["collision_mesh"]}"/></geometry>', "    </collision>"]
    xyz, rpy, geom = shape_geometry(shape, bone_end)
    return ["    <collision>", f"      {origin(xyz, rpy, geo)}", f"      <geometry>{geom}</geometry>",
            "    </collision>"]


# ---- links and joints -----------------------------------------------------------------------------------

def link_lines(link, bone_end):
    lines = [f'  <link name="{link["link"]}">', "    <inertial>",
             f"      {origin(link['com'], (0, 0, 0))}",
             f'      <mass value="{num(link["mass"])}"/>',
             f"      {inertia_tag(inertia_values(link['mass'], link['inertia']))}",
             "    </inertial>"]
    shapes = link.get("shapes", [])
    for shape in shapes:
        lines += visual_lines(shape, bone_end, link["material"])
    for shape in shapes:
        lines += collision_lines(shape, bone_end)
    return lines + ["  </link>"]


def joint_lines(joint):
    lines = [f'  <joint name="{joint["joint"]}" type="{joint["type"]}">',
             f'    <parent link="{joint["parent"]}"/>',
             f'    <child link="{joint["child"]}"/>',
             f"    {origin(joint['xyz'], joint['rpy'])}"]
    if "axis" in joint:
        lines.append(f'    <axis xyz="{vec(joint["axis"])}"/>')
    if "limit" in joint:
        lim = joint["limit"]
        lines.append(f'    <limit lower="{num(lim["lower"])}" upper="{num(lim["upper"])}" '
                     f'effort="{num(lim["effort"])}" velocity="{num(lim["velocity"])}"/>')
    if "dynamics" in joint:
        dyn = joint["dynamics"]
        lines.append(f'    <dynamics damping="{num(dyn["damping"])}" friction="{num(dyn["friction"])}"/>')
    return lines + ["  </joint>"]


def urdf_text(params):
    """The whole URDF. A link's bone ends at the origin of the (one) joint whose parent it is."""
    elements = params["elements"]
    carried = {}
    for e in elements:
        if "joint" in e:
            carried.setdefault(e["parent"], []).append(e["xyz"])
    blocks = [[f'  <material name="{name}"><color rgba="{vec(rgba)}"/></material>'
               for name, rgba in params["materials"].items()]]
    for e in elements:
        if "link" in e:
            ends = carried.get(e["link"], [])
            blocks.append(link_lines(e, ends[0] if len(ends) == 1 else None))
        else:
            blocks.append(joint_lines(e))
    body = "\n\n".join("\n".join(block) for block in blocks)
    return f'{HEADER}<robot name="{params["name"]}">\n\n{body}\n\n</robot>\n'


def obj_text(box):
    """The convex pad mesh: the corners of an axis-aligned box (finger link frame)."""
    (x0, x1), (y0, y1), (z0, z1) = (box[k] for k in "xyz")
    head = OBJ_HEADER.format(sx=x1 - x0, sy=y1 - y0, sz=z1 - z0, y0=y0, z0=z0, z1=z1)
    corners = itertools.product((x0, x1), (y0, y1), (z0, z1))
    verts = [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in corners]
    faces = ["f " + " ".join(str(i) for i in quad) for quad in OBJ_FACES]
    return head + "\n".join(verts + faces) + "\n"


def render(params=None):
    """{file name: text} for the URDF and each collision mesh the parameter file names."""
    if params is None:
        params = yaml.safe_load(PARAMS.read_text())
    files = {URDF_NAME: urdf_text(params)}
    for e in params["elements"]:
        for shape in e.get("shapes", []):
            if "collision_mesh" in shape:
                files[shape["collision_mesh"]] = obj_text(shape["box"])
    return files


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / URDF_NAME,
                    help="URDF path (default: xarm7.urdf beside this script); meshes go beside it")
    ap.add_argument("--check", action="store_true", help="compare with the files there instead of writing")
    args = ap.parse_args(argv)
    targets = {(args.out if name == URDF_NAME else args.out.parent / name): text
               for name, text in render().items()}
    stale = []
    for path, text in targets.items():
        data = text.encode("utf-8")
        if args.check:
            if not path.is_file() or path.read_bytes() != data:
                stale.append(path)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
    for path in stale:
        print(f"differs from the parameters: {path}", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
