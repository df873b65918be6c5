"""The artifact format: exact round trip, atomic writes, and every corrupt file refused with a clear error."""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from hjreach.artifact import (
    FORMAT_NAME,
    FORMAT_VERSION,
    Artifact,
    Grid,
    SetSpec,
    Table,
    read_artifact,
    write_artifact,
)
from hjreach.errors import ArtifactError, ConfigError, HjreachError


def make_artifact() -> Artifact:
    rng = np.random.default_rng(0)
    g4 = Grid.named(
        ("px", "py", "vx", "vy"),
        ("m", "m", "m/s", "m/s"),
        (-1.0, -2.0, -3.0, -3.0),
        (1.0, 2.0, 3.0, 3.0),
        (5, 6, 7, 8),
        (False, False, False, False),
    )
    g2 = Grid.named(
        ("theta", "omega"), ("rad", "rad/s"), (-np.pi, -2.0), (np.pi, 2.0), (16, 9), (True, False)
    )
    v2 = rng.normal(size=g4.shape)
    vk = rng.normal(size=g4.shape)
    ttt = np.abs(rng.normal(size=g2.shape))
    ttt[0, 0] = np.inf  # never fails within the horizon
    tables = {
        "v_2delta": Table(
            "v_2delta",
            g4,
            v2,
            "value",
            {"ttf2d": SetSpec(0.0, "le", "TTF2D holds where value <= 0")},
            0.0123,
            "interp 0.01 + disc 0.0023",
            {"horizon_s": 0.2, "value_units": "m"},
        ),
        "v_kdelta": Table(
            "v_kdelta",
            g4,
            vk,
            "value",
            {"phi_safer": SetSpec(0.0, "gt", "PhiSafer holds where value > 0")},
            0.02,
            "interp",
            {"horizon_s": 0.3, "k": 3},
        ),
        "ttf": Table("ttf", g2, ttt, "time_to_failure", attrs={"units": "s"}),
        "control": Table(
            "control",
            g2,
            rng.uniform(-1, 1, size=g2.shape + (2,)),
            "control",
            channels=("thrust", "torque"),
            interpolation="nearest",
        ),
    }
    return Artifact(
        model="toy",
        delta=0.1,
        params={"a_max": 0.5, "k": 3, "names": ["a", "b"], "nested": {"x": 1}},
        command="hjreach synth toy --delta 0.1",
        ac_period=0.01,
        sc_period=0.02,
        input_set={"type": "box", "lo": [-1.0, -1.0], "hi": [1.0, 1.0], "topic": "cmd"},
        tables=tables,
        scalars={"TEB": 0.41, "cost_star": 0.0123, "T_max": float("inf")},
        meta={"note": "unit test"},
    )


@pytest.fixture()
def written(tmp_path: Path) -> tuple[Path, Artifact]:
    art = make_artifact()
    path = write_artifact(tmp_path / "toy.h5", art)
    return path, art


# ------------------------------------------------------------------------------ round trip


def test_round_trip_is_exact(written):
    path, art = written
    back = read_artifact(path)
    assert back.same_content(art)
    for name, t in art.tables.items():
        b = back.tables[name]
        assert b.values.dtype == np.float32 and b.values.shape == t.values.shape
        assert np.array_equal(b.values, t.values)
        assert b.grid == t.grid and b.sets == t.sets and b.attrs == t.attrs
        assert b.margin == t.margin and b.margin_source == t.margin_source
        assert b.channels == t.channels and b.interpolation == t.interpolation and b.kind == t.kind
        assert b.checksum == t.checksum
    assert back.scalars == art.scalars and back.params == art.params
    assert back.input_set == art.input_set and back.state_axes == (
        "px",
        "py",
        "vx",
        "vy",
        "theta",
        "omega",
    )
    assert back.meta["note"] == "unit test"
    assert back.meta["format"] == FORMAT_NAME and back.meta["format_version"] == FORMAT_VERSION
    assert back.meta["created"].endswith("Z") and back.meta["hjreach_version"]
    # a second write of what was read gives the same content again
    again = read_artifact(write_artifact(path.parent / "again.h5", back))
    assert again.same_content(art) and again.meta["note"] == "unit test"


def test_values_are_loaded_not_lazy(written):
    path, art = written
    back = read_artifact(path)
    os.unlink(path)  # the file is gone: the arrays must still be usable
    assert isinstance(back.tables["v_2delta"].values, np.ndarray)
    assert float(back.tables["v_2delta"].values.sum()) == pytest.approx(
        float(art.tables["v_2delta"].values.sum())
    )
    assert not back.tables["v_2delta"].values.flags.writeable  # frozen records


def test_sets_default_their_conservative_answer():
    art = make_artifact()
    assert art.tables["v_2delta"].sets["ttf2d"].when_unsure is True
    assert art.tables["v_kdelta"].sets["phi_safer"].when_unsure is False


def test_file_is_plain_hdf5_with_documented_layout(written):
    path, _ = written
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == FORMAT_NAME and int(f.attrs["format_version"]) == FORMAT_VERSION
        assert json.loads(f.attrs["tables"]) == ["v_2delta", "v_kdelta", "ttf", "control"]
        g = f["tables/v_2delta"]
        assert g["values"].dtype == np.dtype("<f4") and g["values"].shape == (5, 6, 7, 8)
        assert json.loads(g.attrs["axes"]) == ["px", "py", "vx", "vy"]
        assert list(g.attrs["shape"]) == [5, 6, 7, 8]
        assert json.loads(g.attrs["sets"])["ttf2d"]["holds"] == "le"
        assert float(f["scalars"].attrs["TEB"]) == 0.41


def test_atomic_write_leaves_old_file_on_failure(tmp_path, monkeypatch):
    path = write_artifact(tmp_path / "a.h5", make_artifact())
    before = path.read_bytes()

    def boom(*a, **k):
        raise RuntimeError("simulated crash mid-write")

    monkeypatch.setattr(Table, "write", boom)
    with pytest.raises(RuntimeError):
        write_artifact(path, make_artifact())
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["a.h5"]  # no temporary left behind


# ------------------------------------------------------------------------------ construction refusals


def test_bad_records_are_refused_at_construction():
    with pytest.raises(ConfigError, match="lo < hi"):
        Grid.named(("x",), ("m",), (1.0,), (1.0,), (5,))
    with pytest.raises(ConfigError, match="at least 2 points"):
        Grid.named(("x",), ("m",), (0.0,), (1.0,), (1,))
    g = Grid.named(("x",), ("m",), (0.0,), (1.0,), (5,))
    with pytest.raises(ConfigError, match="shape"):
        Table("v", g, np.zeros(4))
    with pytest.raises(ConfigError, match="NaN or infinite"):
        Table("v", g, np.array([0, 1, np.nan, 2, 3.0]))
    with pytest.raises(ConfigError, match="'le' or 'gt'"):
        SetSpec(0.0, "lt")
    with pytest.raises(ConfigError, match="channel"):
        Table("u", g, np.zeros((5, 1)), "control")
    with pytest.raises(ConfigError, match="delta"):
        Artifact(
            "m", 0.0, {}, "", {"type": "box", "lo": [0], "hi": [1], "topic": "u"}, 0.01, 0.01, {}
        )
    with pytest.raises(ConfigError, match="input_set"):
        Artifact("m", 0.1, {}, "", {"type": "triangle"}, 0.01, 0.01, {})


# ------------------------------------------------------------------------------ corrupt files


def _refused(path: Path, check: str) -> ArtifactError:
    with pytest.raises(ArtifactError) as ei:
        read_artifact(path)
    e = ei.value
    assert isinstance(e, HjreachError)
    assert e.check == check, f"expected check {check!r}, got {e.check!r}: {e}"
    assert str(path) in str(e) and check in str(e)
    return e


def test_truncated_file_refused(written):
    path, _ = written
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    _refused(path, "open")


def test_not_hdf5_and_missing_file_refused(tmp_path):
    p = tmp_path / "junk.h5"
    p.write_text("hello")
    _refused(p, "open")
    _refused(tmp_path / "absent.h5", "open")


def test_wrong_format_name_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        f.attrs["format"] = "something-else"
    _refused(path, "wrong format")


def test_wrong_version_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = np.int64(FORMAT_VERSION + 1)
    e = _refused(path, "unsupported version")
    assert f"format_version {FORMAT_VERSION + 1}" in str(e)


def test_missing_table_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        del f["tables/v_kdelta"]
    e = _refused(path, "missing table")
    assert "v_kdelta" in str(e)


def test_reader_can_require_tables(written):
    path, _ = written
    with pytest.raises(ArtifactError, match="'v_3delta' is required by the reader") as ei:
        read_artifact(path, required_tables=("v_2delta", "v_3delta"))
    assert ei.value.check == "missing table"


def test_missing_attribute_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        del f["tables/v_2delta"].attrs["margin"]
    e = _refused(path, "missing attribute")
    assert "margin" in str(e) and "v_2delta" in str(e)


def test_nan_values_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        ds = f["tables/v_2delta/values"]
        v = ds[...]
        v[1, 2, 3, 4] = np.nan
        ds[...] = v
        # even with a matching checksum the NaN is refused
        import hashlib

        f["tables/v_2delta"].attrs["sha256"] = hashlib.sha256(v.astype("<f4").tobytes()).hexdigest()
    e = _refused(path, "non-finite values")
    assert "(1, 2, 3, 4)" in str(e)


def test_checksum_mismatch_refused_values_rewritten(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        ds = f["tables/v_kdelta/values"]
        v = ds[...]
        v[0, 0, 0, 0] += 1e-3
        ds[...] = v
    e = _refused(path, "checksum mismatch")
    assert "v_kdelta" in str(e)


def test_checksum_mismatch_refused_raw_byte_flip(tmp_path):
    path = write_artifact(tmp_path / "raw.h5", make_artifact(), compress=False)
    with h5py.File(path, "r") as f:
        offset = f[
            "tables/v_2delta/values"
        ].id.get_offset()  # contiguous storage: raw bytes in place
    assert offset is not None
    with open(path, "r+b") as fh:
        fh.seek(offset + 17)
        b = fh.read(1)
        fh.seek(offset + 17)
        fh.write(bytes([b[0] ^ 0x01]))  # flip the lowest mantissa bit of one value
    _refused(path, "checksum mismatch")


def test_shape_mismatch_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        f["tables/v_2delta"].attrs["shape"] = np.array([5, 6, 7, 9])
    _refused(path, "shape mismatch")


def test_bad_grid_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        f["tables/v_2delta"].attrs["hi"] = np.array([-1.0, 2.0, 3.0, 3.0])  # lo == hi on axis px
    e = _refused(path, "bad grid")
    assert "px" in str(e)


def test_unparsable_json_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        f.attrs["params"] = "{not json"
    e = _refused(path, "bad JSON")
    assert "params" in str(e)


def test_flipped_safe_side_of_a_well_known_set_refused(written):
    """A file that says ttf2d is `when_unsure = false` would answer "no need to switch" off the grid
    and for NaN states: the safe side of phi_safe / phi_safer / ttf2d is fixed, not the file's to flip."""
    path, _ = written
    with h5py.File(path, "r+") as f:
        sets = json.loads(f["tables/v_2delta"].attrs["sets"])
        sets["ttf2d"]["when_unsure"] = False
        f["tables/v_2delta"].attrs["sets"] = json.dumps(sets)
    e = _refused(path, "bad set")
    assert "when_unsure must be True for 'ttf2d'" in str(e)
    with pytest.raises(ConfigError, match="when_unsure must be False for 'phi_safer'"):
        Table(
            "v",
            Grid.named(("x",), ("m",), (0.0,), (1.0,), (2,)),
            [0.0, 1.0],
            sets={"phi_safer": SetSpec(0.0, "gt", "", True)},
        )


def test_set_over_axes_outside_state_axes_refused(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        f.attrs["state_axes"] = json.dumps(["px", "py", "vx"])  # v_2delta also needs vy
    e = _refused(path, "bad set")
    assert "'vy'" in str(e) and "v_2delta" in str(e)


def test_scalars_must_be_a_group(written):
    path, _ = written
    with h5py.File(path, "r+") as f:
        del f["scalars"]
        f.create_dataset("scalars", data=[1.0])
    _refused(path, "missing group")


@pytest.mark.parametrize("holds,when_unsure", [("gt", False), ("le", True)])
def test_float32_rounding_across_a_level_refused(holds, when_unsure):
    """0.0999999999 is outside {V > 0.1} (inside {V <= 0.1}) but its float32 is 0.10000000149 > 0.1:
    stored with margin 0 the node would be claimed safe (surely in PhiSafer / surely out of TTF2D).
    Refused, and accepted once the margin covers the rounding."""
    from synth.margins import float32_term

    g = Grid.named(("x",), ("m",), (0.0,), (1.0,), (3,))
    v = np.array([0.0999999999, 0.05, 0.3]) if holds == "gt" else np.array([0.0999999999, 0.3, 0.0])
    name = "phi_safer" if not when_unsure else "ttf2d"
    spec = SetSpec(0.1, holds, "", when_unsure)
    with pytest.raises(ConfigError, match=r"float32 moves 1 node\(s\) of set"):
        Table("v", g, v, sets={name: spec})
    Table("v", g, v, sets={name: spec}, margin=float32_term(v).value)
    Table("v", g, v.astype(np.float32), sets={name: spec})  # already float32: nothing is rounded
