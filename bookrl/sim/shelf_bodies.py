"""The shelf in one PyBullet client: base and back boards, two side walls, the neighbour books, the floor.

Static neighbours (the paper) are two pools of fixed boxes built once and moved into place every
episode; dynamic neighbours (env.neighbours=dynamic) are movable bodies made anew every episode.
Where they go comes from bookrl.shelf (NEIGHBOUR_DTYPE records, wall faces).
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from bookrl.errors import require
from bookrl.sim.bodies import FAR_AWAY, box_body, box_shape_kwargs, finish_box_contacts, rigid_body

# Largest neighbour box; smaller static books are represented by moving it (see _place_static).
NEIGH_BOX_THICKNESS_M = 0.040
NEIGH_BOX_HEIGHT_M = 0.300
DYNAMIC_REAR_GAP_M = 0.001  # dynamic neighbours: rear face this far off the back board (no initial contact)
WOOD_RGBA = (0.55, 0.38, 0.22, 1.0)
# The floor: a static slab whose top is env.shelf.floor_z_m, FLOOR_HALF_SIZE_M either side of the robot base in x
# and y (the robot reaches < 1 m; FAR_AWAY, where unused bodies wait, lies outside it), FLOOR_THICKNESS_M thick.
FLOOR_HALF_SIZE_M = 2.0
FLOOR_THICKNESS_M = 0.1
FLOOR_RGBA = (0.5, 0.5, 0.5, 1.0)
# ShelfBodies.measure writes this many values: largest displacement, largest tilt, number knocked off, and
# the two slot-side gap faces (point, inward unit normal: 6 values each)
NEIGH_STATE_SIZE = 15
SIDES = (-1.0, 1.0)  # -1: the slot lies at +y of the book; +1: at -y


def _shape_array(shapes: dict, box_contacts: str) -> dict:
    """createCollisionShapeArray keywords with every box child as box_shape_kwargs makes it."""
    if box_contacts == "box":
        return shapes
    n = len(shapes["shapeTypes"])
    out = {
        **shapes,
        "fileNames": [""] * n,
        "meshScales": [[1, 1, 1]] * n,
        "flags": [0] * n,
        "shapeTypes": list(shapes["shapeTypes"]),
        "halfExtents": list(shapes["halfExtents"]),
    }
    for i, kind in enumerate(shapes["shapeTypes"]):
        if kind == p.GEOM_BOX:
            kw = box_shape_kwargs(shapes["halfExtents"][i], box_contacts)
            out["shapeTypes"][i], out["fileNames"][i] = kw["shapeType"], kw["fileName"]
            out["meshScales"][i], out["flags"][i], out["halfExtents"][i] = kw["meshScale"], kw["flags"], [0, 0, 0]
    return out


def _neighbour_rgba(j: int):
    return (0.2 + 0.06 * (j % 5), 0.3, 0.5 - 0.04 * (j % 4), 1.0)


class ShelfBodies:
    def __init__(self, c, env_cfg: dict, num_neighbours: int):
        self.c, self.sh = c, env_cfg["shelf"]
        self.static_maximal = bool(env_cfg["contact"]["static_maximal"])
        self.dynamic_maximal = bool(env_cfg["contact"]["dynamic_maximal"])
        self.box_contacts = str(env_cfg["contact"]["box_contacts"])  # the neighbours' box parts
        self.visuals = bool(env_cfg.get("visuals", False))
        self.dynamic_neighbours = env_cfg["neighbours"] == "dynamic"
        self._build_boards()
        self.static: dict[float, list[int]] = {}
        if not self.dynamic_neighbours:
            sh = self.sh
            half = (sh["slot_depth_m"] / 2, NEIGH_BOX_THICKNESS_M / 2, NEIGH_BOX_HEIGHT_M / 2)
            # One pool per side of the slot (the rounded spine edge faces the slot); unused ones stay far away.
            self.static = {
                side: [self._neighbour(half, side, FAR_AWAY, rgba=_neighbour_rgba(j)) for j in range(num_neighbours)]
                for side in SIDES
            }
        self.floor = self._build_floor()  # after the boards and the static neighbours: their body ids are unchanged
        self.dynamic: list[int] = []
        self.dynamic_start: list[tuple] = []
        self.dynamic_face: list[tuple] = []  # per dynamic neighbour: (side, half thickness m)
        self.gap_pair = (0, 0)  # indices into self.dynamic of the books left and right of the slot

    def _board(self, half, pos):
        # boards and walls stay box primitives: as hulls they made the book-board contact worse (measured,
        # experiments/contact_fidelity/notes.md)
        return box_body(self.c, half, pos, self.sh["lateral_friction"], self.static_maximal, rgba=WOOD_RGBA)

    def _build_boards(self):
        sh = self.sh
        mouth, top, depth = sh["mouth_x_m"], sh["board_top_z_m"], sh["slot_depth_m"]
        half_w, base_t = sh["board_width_m"] / 2, sh["base_board_thickness_m"] / 2
        back_t, back_h = sh["back_board_thickness_m"] / 2, sh["back_board_height_m"] / 2
        self.base_board = self._board(
            (depth / 2 + sh["base_board_overhang_m"], half_w, base_t), (mouth + depth / 2, 0, top - base_t)
        )
        self.back_board = self._board((back_t, half_w, back_h), (mouth + depth + back_t, 0, top + back_h))
        self.walls = [self._board((depth / 2, sh["wall_thickness_m"] / 2, sh["wall_height_m"] / 2), FAR_AWAY) for _ in range(2)]

    def _build_floor(self) -> int:
        sh = self.sh
        require(
            sh["floor_z_m"] < sh["board_top_z_m"] - sh["base_board_thickness_m"],
            f"env.shelf.floor_z_m={sh['floor_z_m']} not allowed; must be below the base board's bottom",
        )
        half = (FLOOR_HALF_SIZE_M, FLOOR_HALF_SIZE_M, FLOOR_THICKNESS_M / 2)
        pos = (0.0, 0.0, sh["floor_z_m"] - FLOOR_THICKNESS_M / 2)
        return box_body(self.c, half, pos, sh["lateral_friction"], self.static_maximal, rgba=FLOOR_RGBA)

    def _neighbour(self, half, side, pos, mass=0.0, rgba=(0.25, 0.35, 0.5, 1.0), visual=True):
        """A neighbour book: a box whose slot-side front edge (its spine edge) is rounded with radius r.

        side = -1: the slot lies at +y of this book; +1: at -y. Local x points into the shelf, so the
        front (mouth) face is at -hx. Compound of two boxes and a cylinder, all exact primitives.
        visual=False: no visual shape (dynamic neighbours are made anew every reset and PyBullet
        frees no shape; only rendering needs them).
        """
        c = self.c
        hx, hy, hz = half
        r = float(self.sh["spine_radius_m"])
        boxes = self.box_contacts
        if r == 0.0:  # square spine (env.shelf.spine_radius_m=0): one exact box
            col = c.createCollisionShape(**box_shape_kwargs(half, boxes))
            vis = c.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba)) if visual else -1
        else:
            shapes = dict(
                shapeTypes=[p.GEOM_BOX, p.GEOM_BOX, p.GEOM_CYLINDER],
                halfExtents=[[hx - r / 2, hy, hz], [r / 2, hy - r / 2, hz], [0, 0, 0]],
                radii=[0, 0, r],
                lengths=[0, 0, 2 * hz],
                collisionFramePositions=[[r / 2, 0, 0], [-hx + r / 2, side * r / 2, 0], [-hx + r, -side * (hy - r), 0]],
            )
            col = c.createCollisionShapeArray(**_shape_array(shapes, boxes))
            vis = (
                -1
                if not visual
                else c.createVisualShapeArray(
                    shapeTypes=shapes["shapeTypes"],
                    halfExtents=shapes["halfExtents"],
                    radii=shapes["radii"],
                    lengths=shapes["lengths"],
                    visualFramePositions=shapes["collisionFramePositions"],
                    rgbaColors=[list(rgba)] * 3,
                )
            )
        b = rigid_body(c, mass, col, vis, pos, self.static_maximal, self.dynamic_maximal)
        c.changeDynamics(b, -1, lateralFriction=self.sh["lateral_friction"])
        finish_box_contacts(c, b, boxes)
        return b

    # ---------------------------------------------------------------- episode
    def remove_dynamic(self):
        """Remove the dynamic neighbours (they are not part of the scene's pristine snapshot)."""
        for b in self.dynamic:
            self.c.removeBody(b)
        self.dynamic, self.dynamic_face = [], []

    def place_neighbours(self, neighbours: np.ndarray):
        """neighbours: bookrl.shelf.NEIGHBOUR_DTYPE records, one per book of the row."""
        if self.dynamic_neighbours:
            self._place_dynamic(neighbours)
        else:
            self._place_static(neighbours)

    def _place_dynamic(self, neighbours):
        back = self.sh["mouth_x_m"] + self.sh["slot_depth_m"]
        mass, window = self.sh["neighbour_mass_kg"], self.sh.get("movable_per_side")
        sides = [float(rec["side"]) for rec in neighbours]  # the row in order of y: side -1 books, the slot, side +1
        self.gap_pair = (len(sides) - 1 - sides[::-1].index(-1.0), sides.index(1.0))
        for j, rec in enumerate(neighbours):
            x_front, y_face, side = rec["x_front_m"], rec["y_face_m"], rec["side"]
            t, h = rec["thickness_m"], rec["height_m"]
            # Front face at x_front (recessed up to 15 mm), rear face off the back board: no initial contact.
            half = ((back - x_front) / 2 - DYNAMIC_REAR_GAP_M / 2, t / 2, h / 2)
            pos = (x_front + half[0], y_face + side * t / 2, rec["z_bottom_m"] + h / 2)
            rank = self.gap_pair[0] - j if side < 0 else j - self.gap_pair[1]  # 0: adjacent to the slot
            movable = window is None or rank < int(window)  # beyond the window: a fixed book (mass 0)
            self.dynamic.append(self._neighbour(half, side, pos, mass=mass if movable else 0.0, visual=self.visuals))
            self.dynamic_face.append((float(side), float(t) / 2))

    def _place_static(self, neighbours):
        # A fixed-size box whose slot-side face and front face sit exactly where the book's would; the
        # unused thickness extends away from the slot (into the next static book) and the unused height
        # sinks into the base board. Static-static overlap costs nothing in Bullet.
        depth = self.sh["slot_depth_m"]
        used = {side: 0 for side in SIDES}
        for rec in neighbours:
            side = rec["side"]
            b = self.static[side][used[side]]
            used[side] += 1
            pos = (
                rec["x_front_m"] + depth / 2,
                rec["y_face_m"] + side * NEIGH_BOX_THICKNESS_M / 2,
                rec["z_bottom_m"] + rec["height_m"] - NEIGH_BOX_HEIGHT_M / 2,
            )
            self.c.resetBasePositionAndOrientation(b, pos, (0, 0, 0, 1))

    def place_walls(self, wall_faces_y_m):
        """Side walls with their inner faces at wall_faces_y_m (bookrl.shelf.shelf_layout): the wall boxes
        are centred outside them (centred on the face, a wall would start inside a movable end book and
        shove it)."""
        sh = self.sh
        x = sh["mouth_x_m"] + sh["slot_depth_m"] / 2
        half_t = sh["wall_thickness_m"] / 2
        walls_y = (float(wall_faces_y_m[0]) - half_t, float(wall_faces_y_m[1]) + half_t)
        for w, y in zip(self.walls, walls_y):
            self.c.resetBasePositionAndOrientation(w, (x, float(y), sh["board_top_z_m"] + sh["wall_height_m"] / 2), (0, 0, 0, 1))

    def mark_start(self):
        """Remember where the dynamic neighbours start (displacement reference)."""
        self.dynamic_start = [self.c.getBasePositionAndOrientation(b)[0] for b in self.dynamic]

    def measure(self, out: np.ndarray) -> None:
        """The dynamic neighbours now, into out (NEIGH_STATE_SIZE values, StateLayout.neigh): [0] largest
        displacement since mark_start (m), [1] largest tilt from upright (rad), [2] how many are knocked off
        (centre below the base-board top or outside the board's top face), [3:9] / [9:15] the slot-side face of
        the book left / right of the slot: its centre point and unit normal into the gap (world frame)."""
        c = self.c
        disp = tilt = 0.0
        off = 0
        for j, (b, start) in enumerate(zip(self.dynamic, self.dynamic_start)):
            pos, quat = c.getBasePositionAndOrientation(b)
            disp = max(disp, float(np.linalg.norm(np.subtract(pos, start))))
            up = 1.0 - 2.0 * (quat[0] ** 2 + quat[1] ** 2)  # body z axis . world z
            tilt = max(tilt, float(np.arccos(np.clip(up, -1.0, 1.0))))
            off += not self._on_board(pos)
            if j in self.gap_pair:
                side, half_t = self.dynamic_face[j]
                normal = -side * np.asarray(c.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 1]
                k = 3 if j == self.gap_pair[0] else 9
                out[k : k + 3] = np.asarray(pos) + half_t * normal
                out[k + 3 : k + 6] = normal
        out[0], out[1], out[2] = disp, tilt, off

    def _on_board(self, pos) -> bool:
        """Centre above the base board's top face (x from its mouth edge to its back edge, y within its width)."""
        sh = self.sh
        x0 = sh["mouth_x_m"] - sh["base_board_overhang_m"]
        x1 = sh["mouth_x_m"] + sh["slot_depth_m"] + sh["base_board_overhang_m"]
        return x0 <= pos[0] <= x1 and abs(pos[1]) <= sh["board_width_m"] / 2 and pos[2] >= sh["board_top_z_m"]
