"""The geometry record (hemosph.io.geometry): what a run writes as geometry.json is the solver's layout (outline,
openings, their laws), readers get it back bit for bit, and the record derived from scene.toml for stores without
one agrees with it wherever scene.toml holds the geometry."""

import json
import tomllib

import numpy as np
import pytest

import hemosph
from hemosph.config.inflow import inlet_speed, inlet_volume, law_from
from hemosph.config.scene import dump_scene
from hemosph.io import geometry
from hemosph.io.store import Recorder, compact, open_store

SCENES = {"cavity": {"numerics.dx": 0.1, "fluid.nu": 0.01}, "channel": {"numerics.dx": 0.00005},
          "duct": {"numerics.dx": 0.0002}, "lv_simplified": {"numerics.dx": 0.0025},
          "lv_realistic": {"numerics.dx": 0.0025}}


def _built(name):
    scene = hemosph.load_scene(name, SCENES[name])
    sim = hemosph.Simulation(scene)  # the layout; no step is taken, nothing is compiled
    return scene, sim


@pytest.mark.parametrize("name", sorted(SCENES))
def test_record_is_the_layout_of_the_run(name):
    scene, sim = _built(name)
    rec = geometry.geometry_record(scene, sim.layout, sim.openings)
    assert json.loads(json.dumps(rec)) == rec  # plain JSON, floats exact
    assert rec["scene_type"] == scene.scene.type and rec["source"] == "run"
    assert len(rec["openings"]) == len(sim.openings)
    for op, orec in zip(sim.openings, rec["openings"]):
        assert orec["index"] == op.index and orec["kind"] in ("inlet", "outlet")
        np.testing.assert_array_equal(orec["segment"][0], op.p0)
        np.testing.assert_array_equal(orec["normal"], op.n)
        assert orec["width"] == op.width and orec["layers"] == op.layers and orec["dx"] == op.dx
        np.testing.assert_allclose(orec["segment"][1], op.p0 + op.width * op.t, rtol=0, atol=1e-15)
    if scene.scene.type == "vessel":
        np.testing.assert_array_equal(rec["outline"], sim.layout.outline)
        inlet = rec["openings"][0]
        assert inlet["kind"] == "inlet" and rec["openings"][1]["kind"] == "outlet"
        law = law_from(inlet["law"])
        for t in np.linspace(0.0, 2.0, 41):  # the recorded law is the run's
            assert inlet_speed(law, t) == inlet_speed(scene.inlet, t)
        assert rec["openings"][1]["pressure"] == scene.outlet.pressure
        assert rec["openings"][1]["inflow"] == scene.outlet.inflow
    else:
        L = scene.geometry.length
        H = L if name == "cavity" else (scene.geometry.height or L)
        np.testing.assert_array_equal(rec["outline"], [[0, 0], [L, 0], [L, H], [0, H]])
        assert rec["period_x"] == (L if name == "channel" else 0.0) == sim.layout.period_x


@pytest.mark.parametrize("name", ["cavity", "channel", "duct", "lv_simplified"])
def test_record_derived_from_scene_toml_agrees_with_the_run(name):
    """For scenes whose scene.toml holds the geometry, from_scene (how an old store is read) gives the run's record:
    the same outline points, segments, normals (from the outline's orientation), widths and laws."""
    scene, sim = _built(name)
    run = geometry.geometry_record(scene, sim.layout, sim.openings)
    derived = geometry.from_scene(tomllib.loads(dump_scene(scene)))
    assert "missing" not in derived and derived["source"] == "scene.toml"
    assert sorted(map(tuple, derived["outline"])) == sorted(map(tuple, run["outline"]))
    assert derived["period_x"] == run["period_x"]
    for a, b in zip(run["openings"], derived["openings"], strict=True):
        for key in ("index", "kind", "name", "normal", "width", "dx"):
            assert a[key] == b[key], key
        np.testing.assert_allclose(a["segment"], b["segment"], rtol=0, atol=1e-15)
        assert a.get("law") == b.get("law") and a.get("pressure") == b.get("pressure")


def test_builder_outline_is_recorded():
    """lv_realistic takes its outline and openings from geometries.lv_realistic: the record holds them, so a reader
    needs no builder (the test may run it; the readers must not)."""
    from geometries.lv_realistic import build_outline

    scene, sim = _built("lv_realistic")
    rec = geometry.geometry_record(scene, sim.layout, sim.openings)
    g = build_outline()
    np.testing.assert_array_equal(rec["outline"], g["outline"])
    for op, key in zip(rec["openings"], ("inlet", "outlet")):
        seg = np.asarray(g[key]["segment"], float)
        np.testing.assert_allclose(sorted(map(tuple, op["segment"])), sorted(map(tuple, seg)), rtol=0, atol=1e-15)
        assert op["width"] == float(np.hypot(*(seg[1] - seg[0])))


def test_recorder_writes_the_record_atomically_and_lists_it(tmp_path):
    scene, sim = _built("lv_simplified")
    rec = geometry.geometry_record(scene, sim.layout, sim.openings)
    with Recorder(tmp_path / "run", dump_scene(scene)) as r:
        path = r.write_geometry(rec)
        assert path.name == "geometry.json" and r.manifest["geometry"] == "geometry.json"
        assert json.loads((tmp_path / "run" / "manifest.json").read_text())["geometry"] == "geometry.json"
        assert not list((tmp_path / "run").glob(".*.tmp"))
    st = open_store(tmp_path / "run")
    assert st.geometry() == rec
    np.testing.assert_array_equal(st.outline(), sim.layout.outline)
    assert st.openings() == rec["openings"]
    # resumed with another record: the original is kept, with a warning
    other = json.loads(json.dumps(rec))
    other["openings"][1]["pressure"] = 10.0
    with Recorder(tmp_path / "run", dump_scene(scene), resume=True) as r:
        with pytest.warns(UserWarning, match="keeping the original"):
            r.write_geometry(other)
    assert open_store(tmp_path / "run").geometry() == rec
    # compact copies it
    assert open_store(compact(tmp_path / "run", tmp_path / "c")).geometry() == rec
    # a record that is not one is refused before anything is written
    with Recorder(tmp_path / "bad", "") as r, pytest.raises(ValueError, match="geometry_version"):
        r.write_geometry({"outline": None})
    assert not (tmp_path / "bad" / "geometry.json").exists()


def test_a_listed_record_that_is_missing_or_newer_is_an_error(tmp_path):
    with Recorder(tmp_path / "run", "") as r:
        r.write_geometry(geometry.from_scene({"scene": {"type": "cavity"}, "geometry": {"length": 1.0}}))
    (tmp_path / "run" / "geometry.json").write_text(json.dumps({"geometry_version": 99}))
    with pytest.raises(ValueError, match="unsupported geometry_version 99"):
        open_store(tmp_path / "run").geometry()
    (tmp_path / "run" / "geometry.json").unlink()
    with pytest.raises(FileNotFoundError, match="the file is missing"):
        open_store(tmp_path / "run").outline()


def test_prescribed_inflow_of_the_recorded_law():
    """inlet_volume of the recorded law and width equals the closed-form integral of the scene's parabolic pulse."""
    scene, sim = _built("lv_simplified")
    inlet = geometry.geometry_record(scene, sim.layout, sim.openings)["openings"][0]
    law, w = law_from(inlet["law"]), inlet["width"]
    half = law.period / 2
    for t1 in (0.05, 0.3, 0.6):
        exact = law.u_peak * w * (t1 ** 2 / half - t1 ** 3 / (3 * half ** 2))
        assert inlet_volume(law, w, 0.0, t1) == pytest.approx(exact, rel=1e-8)


def test_simulate_records_the_geometry_at_run_start(tmp_path):
    scene = hemosph.load_scene("duct", {"numerics.dx": 0.0003, "run.max_steps": 1, "output.progress": False})
    hemosph.simulate(scene, out=tmp_path / "run", t_end=1.0, progress=False)
    st = open_store(tmp_path / "run")
    sim = hemosph.Simulation(scene)
    assert st.manifest["geometry"] == "geometry.json"
    assert st.geometry() == geometry.geometry_record(scene, sim.layout, sim.openings)
