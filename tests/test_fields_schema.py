"""One per-particle field schema (hemosph.config.fields): the solver's samples and frames, the store's units, the
xarray / VTK exports and the synthetic stores all take their columns, units and names from it."""

import numpy as np
import pytest

import hemosph
from hemosph.app.testing import write_synthetic_store
from hemosph.config import fields as F
from hemosph.io import export
from hemosph.io.store import DEFAULT_UNITS, FRAME_COLUMNS, SAMPLE_UNITS, open_store
from hemosph.setup.particles import Particles


@pytest.fixture(scope="module")
def sim():
    scene = hemosph.load_scene("cavity", {"numerics.dx": 0.1, "fluid.nu": 0.01, "tracking.select": "all"})
    return hemosph.Simulation(scene)  # sample_arrays / snapshot_arrays need no step


@pytest.fixture(scope="module")
def duct(tmp_path_factory):
    return open_store(write_synthetic_store(tmp_path_factory.mktemp("schema") / "duct", "duct", n_samples=6))


def test_schema_records_are_complete():
    assert len(F.BY_NAME) == len(F.FIELDS)  # one record per column name
    for f in F.FIELDS:
        assert f.long_name and f.tables and set(f.tables) <= set(F.TABLES), f
        np.dtype(f.dtype if f.dtype != "str" else "U1")  # a numpy dtype
        assert f.sampled or f.final, f


def test_solver_samples_and_frames_are_the_schema(sim):
    rows = sim.sample_arrays()
    assert list(rows) == [f.name for f in F.sampled()]
    frame = sim.snapshot_arrays()
    assert list(frame) == [f.name for f in F.frame_fields()] == list(FRAME_COLUMNS)
    for cols in (rows, frame):
        for name, arr in cols.items():
            assert arr.dtype == np.dtype(F.BY_NAME[name].dtype), name
            assert arr.shape[0] == (sim.P.n if cols is frame else int(np.count_nonzero(sim.P.kind == 0))), name
    # each column is the Particles array its field names (the tracked set is every fluid particle here)
    fluid = np.flatnonzero(sim.P.kind == 0)
    for f in F.sampled():
        if f.attr:
            np.testing.assert_array_equal(rows[f.name], getattr(sim.P, f.attr)[fluid])
    np.testing.assert_array_equal(rows["step"], sim.step_count)
    np.testing.assert_array_equal(rows["t"], sim.t)


def test_particle_arrays_exist_on_particles():
    p = Particles.empty(3)
    for name in F.PARTICLE_ARRAYS:
        assert getattr(p, name).dtype == np.float64 and getattr(p, name).shape == (3,)


def test_store_units_are_the_schema():
    assert SAMPLE_UNITS == F.UNITS
    assert {k: v for k, v in DEFAULT_UNITS.items() if k != "dt"} == F.UNITS and DEFAULT_UNITS["dt"] == "s"
    assert SAMPLE_UNITS["dose"] == "Pa^(2.416/0.785) s" and "id" not in SAMPLE_UNITS and "origin" not in SAMPLE_UNITS


def test_synthetic_store_columns_and_units_are_the_schema(duct):
    samples = duct.schema("samples").names
    assert samples == [f.name for f in F.sampled() if f.name in samples]
    assert set(duct.schema("particles").names) <= {f.name for f in F.final_fields()}
    assert duct.manifest["units"] == {**DEFAULT_UNITS, **F.UNITS}
    with pytest.raises(ValueError, match=r"\['speed'\] are not samples fields"):
        from hemosph.app.testing import _schema_columns

        _schema_columns("samples", {"id": np.zeros(1), "speed": np.zeros(1)})


def test_xarray_attributes_are_the_schema(duct):
    pytest.importorskip("xarray")
    pytest.importorskip("netCDF4")
    ds = export.to_xarray(duct)
    for name, var in ds.variables.items():
        col = {"time": "t", "trajectory": "id"}.get(name, name)
        if col in F.BY_NAME:
            f = F.BY_NAME[col]
            assert var.attrs["long_name"] == f.long_name
            if col == "t":  # a CF time coordinate: seconds since the run's start
                assert var.attrs["units"].startswith("seconds since ")
            else:
                assert var.attrs.get("units", "") == f.units
            for k, v in f.cf:
                assert var.attrs[k] == v
    assert {"trajectory", "time", "x", "y"} <= set(ds.coords)
    assert ds["rowSize"].attrs["long_name"] == "number of observations for this trajectory"
