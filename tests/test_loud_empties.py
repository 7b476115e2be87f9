"""Loud emptiness (issue 24): a reader asked for samples of a store that tracked nothing says so and names
``tracking.select``; an export with nothing to write refuses (exit 2) and writes no file; a snapshot outside
the stored frames says which range exists unless ``nearest=True``.

The store is the issue's reproduction at a tiny size: ``hemosph run cavity --set fluid.nu=0.01`` (the cavity
tracks nothing by default, ``tracking.select = 'none'``), 1/10 instead of 1/40 and 0.05 s instead of 2 s.
"""

import argparse

import numpy as np
import pytest

from hemosph.app import cli
from hemosph.app.testing import write_synthetic_store
from hemosph.io.export import add_cli, to_vtk, to_xarray, write_netcdf
from hemosph.io.store import NoSamples, NotTracked, OutOfRange, Recorder, StoreError, open_store


@pytest.fixture(scope="module")
def cavity(tmp_path_factory):
    out = tmp_path_factory.mktemp("empties") / "cav"
    rc = cli.main(["run", "cavity", "--set", "fluid.nu=0.01", "--set", "numerics.dx=0.1", "--t-end", "0.05",
                   "--threads", "1", "--no-progress", "--out", str(out)])
    assert rc == 0
    st = open_store(out)
    assert st.scene()["tracking"]["select"] == "none" and not st.part_paths("samples")
    return st


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    """A store that tracked particles (synthetic duct, ids of its particles)."""
    return open_store(write_synthetic_store(tmp_path_factory.mktemp("tracked") / "duct", "duct", n_samples=6))


def _export(*args):
    p = argparse.ArgumentParser(prog="hemosph")
    add_cli(p.add_subparsers(dest="cmd", required=True))
    a = p.parse_args(["export", *args])
    return a.func(a)


# --- readers --------------------------------------------------------------------------------------------
def test_history_of_a_store_that_tracked_nothing_names_tracking_select(cavity):
    with pytest.raises(NoSamples, match=r"has no samples: .*tracking\.select = 'none'.*tracking\.select=all"):
        cavity.history([12, 40])
    assert issubclass(NoSamples, StoreError)


def test_samples_of_a_store_that_tracked_nothing_names_tracking_select(cavity):
    with pytest.raises(NoSamples, match=r"tracking\.select = 'none'"):
        cavity.samples()
    with pytest.raises(NoSamples):
        cavity.samples(columns=["id", "t"], filters=[("t", ">=", 0.0)])


def test_history_of_untracked_ids_says_which_ids_exist(tracked):
    sm = tracked.samples(columns=["id"])
    n = sm["id"].nunique()
    with pytest.raises(NotTracked, match=rf"no samples of id\(s\) 999999: it tracked {n} particles, ids between "
                                         rf"{sm['id'].min()} and {sm['id'].max()} \(e\.g\. {sm['id'].min()}, "):
        tracked.history([999999])
    assert tracked.history([]).empty  # nothing asked, nothing said
    some = int(sm["id"].iloc[0])
    assert set(tracked.history([some, 999999]).index.get_level_values("id")) == {some}  # partly tracked: rows


def test_samples_with_a_filter_that_matches_nothing_stay_an_empty_frame(tracked):
    assert tracked.samples(columns=["id"], filters=[("t", "<", -1.0)]).empty


def test_snapshot_outside_the_stored_frames_raises_with_the_range(cavity):
    t_last = float(cavity.frames()["t"].max())
    with pytest.raises(OutOfRange, match=rf"frames for t in \[0, {t_last:.6g}\] s .*t = 20 s lies outside"):
        cavity.snapshot(20)
    with pytest.raises(OutOfRange):
        cavity.snapshot(-0.5)
    assert float(cavity.snapshot(20, nearest=True)["t"].iloc[0]) == t_last  # explicitly nearest
    assert float(cavity.snapshot(t_last)["t"].iloc[0]) == t_last  # the range's ends are inside
    assert float(cavity.snapshot(0.0)["t"].iloc[0]) == 0.0


# --- exports --------------------------------------------------------------------------------------------
def test_export_xarray_of_a_store_that_tracked_nothing_refuses_and_writes_no_file(cavity, tmp_path, capsys):
    pytest.importorskip("xarray")
    out = tmp_path / "t.nc"
    assert _export("xarray", str(cavity.path), "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "has no samples" in err and "tracking.select" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(NoSamples):
        to_xarray(cavity)


def test_export_xarray_of_untracked_ids_refuses(tracked, tmp_path, capsys):
    pytest.importorskip("xarray")
    assert _export("xarray", str(tracked.path), "--ids", "999999", "--out", str(tmp_path / "t.nc")) == 2
    assert "no samples of id(s) 999999" in capsys.readouterr().err and not (tmp_path / "t.nc").exists()


def test_write_netcdf_refuses_a_dataset_without_trajectories(tmp_path):
    xr = pytest.importorskip("xarray")
    from hemosph.io.export import _netcdf_engine

    if _netcdf_engine() is None:
        pytest.skip("no netCDF engine")
    ds = xr.Dataset({"x": (("trajectory", "obs"), np.zeros((0, 0)))})
    with pytest.raises(ValueError, match="no trajectories"):
        write_netcdf(ds, tmp_path / "empty.nc")
    assert list(tmp_path.iterdir()) == []


def test_export_vtk_never_announces_a_pathlines_file_it_did_not_write(cavity, tmp_path, capsys):
    pytest.importorskip("pyvista")
    out = tmp_path / "v"
    assert _export("vtk", str(cavity.path), "--out", str(out)) == 0
    cap = capsys.readouterr()
    assert "pathlines.vtp" not in cap.out and "frames.pvd" in cap.out
    assert f"({len(cavity.frames())} frames)" in cap.out
    assert "no pathlines.vtp written" in cap.err and "tracking.select" in cap.err
    assert (out / "frames.pvd").is_file() and not (out / "pathlines.vtp").exists()


def test_export_vtk_of_a_store_with_nothing_refuses_and_creates_nothing(tmp_path, capsys):
    pytest.importorskip("pyvista")
    run = tmp_path / "run"
    with Recorder(run, 'name = "box"\n'):
        pass
    out = tmp_path / "v"
    assert _export("vtk", str(run), "--out", str(out)) == 2
    assert "nothing to export" in capsys.readouterr().err and not out.exists()
    with pytest.raises(StoreError, match="no frames"):
        to_vtk(open_store(run), out)
