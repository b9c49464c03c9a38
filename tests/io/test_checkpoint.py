"""Checkpoints restore every State field exactly (dtype, value, bits)."""
import dataclasses

import numpy as np
import pytest

from sandflow.io import checkpoint
from sandflow.io.checkpoint import CheckpointError, _decode, _encode, load_checkpoint, save_checkpoint
from sandflow.solver.state import State


@dataclasses.dataclass
class Thing:
    """Stands for a dataclass held by State (e.g. a rigid body): restored field by field, with
    fields computed in __post_init__ as saved, not recomputed."""

    name: str
    x: np.ndarray
    angle: float
    count: int = 0
    cached: np.ndarray = dataclasses.field(init=False)

    def __post_init__(self):
        self.x = self.x / np.linalg.norm(self.x)      # would change the bits if rerun
        self.cached = self.x * 2


def test_state_round_trip_bitwise(tmp_path):
    rng = np.random.default_rng(0)
    st = State(x=rng.random((50, 3)), v=rng.standard_normal((50, 3)), m=rng.random(50),
               t=0.1 + 0.2, steps=17, pressure=rng.random(30), stress=rng.random(40),
               density_potential=None)
    st.extras["flag"] = np.arange(3)
    save_checkpoint(tmp_path, 4, st, {"totals": {"steps": 17}})
    ck = load_checkpoint(tmp_path)
    assert ck.frame == 4 and ck.meta["totals"] == {"steps": 17}
    for f in dataclasses.fields(State):
        a, b = getattr(st, f.name), getattr(ck.state, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b), f.name
        elif isinstance(a, dict):
            assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
        else:
            assert a == b and type(a) is type(b), f.name


@pytest.fixture
def thing_allowed(monkeypatch):
    monkeypatch.setitem(checkpoint.CHECKPOINT_TYPES, f"{__name__}:Thing", Thing)


def test_dataclasses_in_lists_restored_as_saved(thing_allowed):
    things = [Thing("a", np.array([3.0, 4.0, 1e-3]), 0.25, 2), Thing("b", np.ones(3), -1.0)]
    arrays = {}
    kind = _encode(things, "bodies", arrays)
    back = _decode(kind, "bodies", arrays)
    for a, b in zip(things, back):
        assert type(b) is Thing and b.name == a.name and b.count == a.count
        assert np.array_equal(a.x, b.x) and np.array_equal(a.cached, b.cached)
        assert a.angle == b.angle and type(b.angle) is float


def test_unsupported_field_is_an_error():
    with pytest.raises(TypeError, match="cannot be checkpointed"):
        _encode({"a": object()}, "extras2", {})


def test_damaged_checkpoint(tmp_path):
    (tmp_path / "checkpoint.npz").write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match="not a readable sandflow checkpoint"):
        load_checkpoint(tmp_path)


def test_a_class_outside_the_table_is_neither_written_nor_imported(tmp_path):
    with pytest.raises(TypeError, match="not in checkpoint.CHECKPOINT_TYPES"):
        _encode([Thing("a", np.ones(3), 0.0)], "bodies", {})
    # a crafted checkpoint naming a module to import: refused, the module is not loaded
    import sys
    st = State(x=np.zeros((1, 2)), v=np.zeros((1, 2)), m=np.ones(1))
    save_checkpoint(tmp_path, 0, st, {})
    path = tmp_path / "checkpoint.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    import json
    meta = json.loads(arrays["meta"].tobytes().decode())
    meta["fields"]["bodies"] = {"list": [{"class": "antigravity:geohash", "fields": {}}]}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(path, **arrays)
    assert "antigravity" not in sys.modules
    with pytest.raises(CheckpointError, match="do not match its checksum"):
        load_checkpoint(tmp_path)
    # with the checksum recomputed (it is no signature) the class table still refuses it
    data = {k: v for k, v in arrays.items() if k != "meta"}
    meta["checksum"] = checkpoint._checksum(data, meta)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(path, **arrays)
    with pytest.raises(CheckpointError, match="not one a sandflow checkpoint holds"):
        load_checkpoint(tmp_path)
    assert "antigravity" not in sys.modules


def test_edited_arrays_and_other_formats_are_refused(tmp_path):
    import json
    st = State(x=np.zeros((3, 2)), v=np.zeros((3, 2)), m=np.ones(3), t=0.5)
    save_checkpoint(tmp_path, 1, st, {})
    path = tmp_path / "checkpoint.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    edited = dict(arrays, x=arrays["x"] + 1.0)
    np.savez(path, **edited)
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(tmp_path)
    meta = json.loads(arrays["meta"].tobytes().decode())
    for fmt in (0, 4, "3", 3.0, True):
        np.savez(path, **dict(arrays, meta=np.frombuffer(json.dumps(dict(meta, format=fmt)).encode(),
                                                         dtype=np.uint8)))
        with pytest.raises(CheckpointError, match="checkpoint format"):
            load_checkpoint(tmp_path)
    np.savez(path, **dict(arrays, meta=np.frombuffer(b"[1, 2]", dtype=np.uint8)))
    with pytest.raises(CheckpointError, match="checkpoint format None"):
        load_checkpoint(tmp_path)


def test_a_body_written_under_the_old_module_name_resumes(tmp_path):
    """Checkpoints written before the solver/ subpackage name ``sandflow.bodies:RigidBody``."""
    from sandflow.solver.bodies import RigidBody
    arrays = {}
    fields = [f.name for f in dataclasses.fields(RigidBody)]
    kind = {"class": "sandflow.bodies:RigidBody", "fields": {}}
    for i, name in enumerate(fields):
        arrays[f"b__0__{name}"] = np.asarray(float(i))
        kind["fields"][name] = "float"
    back = _decode({"list": [kind]}, "b", arrays)[0]
    assert type(back) is RigidBody and [getattr(back, n) for n in fields] == list(map(float, range(len(fields))))


def test_a_2d_body_round_trips_with_its_array_shapes(tmp_path):
    """A 2D body's 0-d arrays (its moment of inertia) come back 0-d, not as 1-element arrays
    (which made the mass matrix take a scalar from a 1-d array after every resume)."""
    from sandflow.solver.bodies import RigidBody
    body = RigidBody("sphere", 2.0, np.array([0.1, 0.2]), np.zeros(2), radius=0.03)
    st = State(x=np.zeros((2, 2)), v=np.zeros((2, 2)), m=np.ones(2), bodies=[body])
    save_checkpoint(tmp_path, 0, st, {})
    back = load_checkpoint(tmp_path).state.bodies[0]
    for f in dataclasses.fields(RigidBody):
        a, b = getattr(body, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert a.shape == b.shape and np.array_equal(a, b), f.name
    assert np.array_equal(back.mass_matrix_inverse(), body.mass_matrix_inverse())
