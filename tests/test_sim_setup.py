"""The typed scene setup and shelf records: one field list everywhere, and the pool carries them unchanged."""

from dataclasses import fields

import numpy as np

from bookrl.scenario import NUM_NEIGHBOURS, sample_scenarios, take
from bookrl.shelf import NEIGHBOUR_DTYPE, neighbour_rows, shelf_layout
from bookrl.sim.setup import SETUP_NAMES, SceneSetups, read_setup, setup_fields, write_setups
from tests.conftest import make_cfg


def test_setup_fields_agree():
    assert SETUP_NAMES == tuple(f.name for f in fields(SceneSetups)) == tuple(setup_fields(7))
    assert setup_fields(7)["neighbours"] == ((NUM_NEIGHBOURS,), NEIGHBOUR_DTYPE)


def test_neighbour_records_sit_on_both_sides_of_the_slot():
    cfg = make_cfg()
    row = take(sample_scenarios(cfg.env, 7, 1, 0.003, 1.0, "broad", 7), 0)
    lay = shelf_layout(row, cfg.env.shelf)
    rec = neighbour_rows(row, lay, cfg.env.shelf)
    assert rec.dtype == NEIGHBOUR_DTYPE and rec.shape == (NUM_NEIGHBOURS,)
    k = int(row["slot_index"])
    # the two books beside the gap face it: their slot-side faces are the gap's edges
    assert abs(rec["y_face_m"][k + 1] - rec["y_face_m"][k] - lay.slot_width_m) < 1e-12
    assert np.all(rec["side"][: k + 1] == -1.0) and np.all(rec["side"][k + 1 :] == 1.0)
    assert lay.wall_faces_y_m[0] < rec["y_face_m"].min() and rec["y_face_m"].max() < lay.wall_faces_y_m[1]


def test_shared_arrays_carry_the_setup_exactly():
    rng = np.random.default_rng(0)
    spec = setup_fields(7)
    arrays = {name: np.zeros((5,) + shape, dtype) for name, (shape, dtype) in spec.items()}
    batch = {name: np.zeros((2,) + shape, dtype) for name, (shape, dtype) in spec.items()}
    for name, a in batch.items():
        for field in a.dtype.names or [None]:
            view = a if field is None else a[field]
            view[...] = rng.standard_normal(view.shape)
    write_setups(arrays, np.array([1, 3]), SceneSetups(**batch))
    for j, i in enumerate((1, 3)):
        got = read_setup(arrays, i)
        for name in SETUP_NAMES:
            assert np.array_equal(getattr(got, name), batch[name][j])
    assert not np.any(arrays["q0"][[0, 2, 4]])
