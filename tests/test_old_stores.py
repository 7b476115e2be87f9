"""Stores written by the release before the geometry record (tests/data/stores, hemosph a09b717) open with today's
readers: geometry from their scene.toml where it holds it, a clear GeometryMissing naming what it lacks where
the scene took it from a geometry builder, and never the builder or the engine."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hemosph.app.testing import assert_ids_unique, assert_no_wall_crossing, fluid_region
from hemosph.io.geometry import GeometryMissing
from hemosph.io.store import compact, open_store

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "stores"
SIMPLIFIED = DATA / "lv_simplified_a09b717"
REALISTIC = DATA / "lv_realistic_a09b717"


def test_old_stores_open_and_read():
    for path in (SIMPLIFIED, REALISTIC):
        st = open_store(path)
        assert st.status == "finished" and "geometry" not in st.manifest
        assert not (path / "geometry.json").exists()
        assert len(st.frames()) == 2 and not st.globals().empty and not st.particles().empty
        assert st.geometry()["source"] == "scene.toml"
        assert_ids_unique(st)
    assert len(open_store(SIMPLIFIED).samples()) > 0


def test_old_vessel_store_geometry_comes_from_its_scene():
    st = open_store(SIMPLIFIED)
    sc = st.scene()
    rec = st.geometry()
    assert "missing" not in rec and rec["scene_type"] == "vessel"
    np.testing.assert_array_equal(st.outline(), sc["geometry"]["outline"])
    inlet, outlet = st.openings()
    assert (inlet["index"], inlet["kind"], outlet["index"], outlet["kind"]) == (0, "inlet", 1, "outlet")
    assert inlet["segment"] == sc["inlet"]["segment"] and outlet["segment"] == sc["outlet"]["segment"]
    # both openings lie on the top edge y = 0 of the ventricle, which lies below it: the inward normal is -y
    assert inlet["normal"] == [0.0, -1.0] and outlet["normal"] == [0.0, -1.0]
    assert inlet["width"] == pytest.approx(0.02, rel=1e-12) and outlet["width"] == pytest.approx(0.02, rel=1e-12)
    assert inlet["law"] == {"waveform": "parabolic", "u_peak": 0.4, "period": 0.6, "t_table": [], "u_table": [],
                            "ramp": 0.0}
    assert (outlet["pressure"], outlet["inflow"]) == (0.0, "total")
    assert_no_wall_crossing(st)


def test_old_builder_store_names_the_missing_geometry():
    st = open_store(REALISTIC)
    assert st.scene()["geometry"]["builder"] == "lv_realistic"
    rec = st.geometry()
    assert set(rec["missing"]) == {"outline", "openings[0].segment", "openings[1].segment"}
    with pytest.raises(GeometryMissing, match=r"does not record the outline: it has no geometry\.json .*"
                                              r"geometry builder 'lv_realistic'"):
        st.outline()
    with pytest.raises(AssertionError, match="does not record the outline"):
        fluid_region(st)
    # what the scene does hold is still read: the openings' kinds and the inflow law
    inlet, outlet = st.openings()
    assert inlet["kind"] == "inlet" and inlet["segment"] is None and inlet["law"]["waveform"] == "table"
    assert inlet["law"]["t_table"] == st.scene()["inlet"]["t_table"] and outlet["kind"] == "outlet"


def test_compact_of_an_old_store_keeps_it_without_a_record(tmp_path):
    out = compact(SIMPLIFIED, tmp_path / "c")
    assert not (out / "geometry.json").exists() and "geometry" not in json.loads((out / "manifest.json").read_text())
    np.testing.assert_array_equal(open_store(out).outline(), open_store(SIMPLIFIED).outline())


def _prescribed(law, t1, width):
    """int_0^t1 U dt W of the parabolic pulse U = u_peak (1 - ((t - T/2) / (T/2))^2) (t1 < T), in closed form."""
    u, half = law["u_peak"], law["period"] / 2
    return u * width * (t1 ** 2 / half - t1 ** 3 / (3 * half ** 2))


# the readers in a process where the geometry builders, the setup layer and the run layer cannot be imported
BLOCKED = """
import json, sys
for name in ("geometries", "hemosph.setup", "hemosph.run", "hemosph.app.simulate"):
    sys.modules[name] = None  # importing them now raises ImportError
import numpy as np
from hemosph.io.store import open_store
from analysis import report, residence

out = {}
for name, run, rep in zip(("simplified", "realistic"), sys.argv[1:3], sys.argv[3:5]):
    st = open_store(run)
    r = report.make_report(st, rep, progress=False,
                           pieces=["velocity", "pathlines", "residence_map", "residence_distribution", "shear"])
    out[name] = {"pieces": {p.name: [p.status, p.reason] for p in r.pieces},
                 "summary": r.summary.read_text(), "kinds": residence.opening_kinds(st),
                 "outline": None if residence.store_outline(st) is None else residence.store_outline(st).tolist()}
out["loaded"] = sorted(m for m in sys.modules if m.startswith(("geometries", "hemosph.setup", "hemosph.run"))
                       and sys.modules[m] is not None)
print(json.dumps(out, default=str))
"""


def test_report_of_old_stores_runs_without_builder_or_engine(tmp_path):
    """Regression: Store.outline and the report imported geometries.<builder> to recompute an old store's outline and
    inlet, and the report hemosph.run.openbc for the inflow law; with those unimportable the report still reads
    both old stores, from their own scene.toml, and says what the builder store lacks."""
    res = subprocess.run([sys.executable, "-c", BLOCKED, str(SIMPLIFIED), str(REALISTIC), str(tmp_path / "r1"),
                          str(tmp_path / "r2")], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-4000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["loaded"] == []
    simp, real = out["simplified"], out["realistic"]
    assert all(status == "done" for status, _ in simp["pieces"].values()), simp["pieces"]
    assert simp["kinds"] == {"0": "inlet", "1": "outlet"} and simp["outline"] is not None
    st = open_store(SIMPLIFIED)
    g = st.globals()
    presc = _prescribed(st.openings()[0]["law"], float(g["t"].iloc[-1]), 0.02)
    assert f"vs prescribed {presc:.4g} m^2" in simp["summary"]
    assert "does not record" not in simp["summary"]
    # the builder store: the outline and the inlet are named as missing, the pieces that need no outline are made
    assert real["outline"] is None and real["kinds"] == {"0": "inlet", "1": "outlet"}
    assert "does not record the outline" in real["summary"] and "lv_realistic" in real["summary"]
    assert "prescribed inflow not computed: GeometryMissing" in real["summary"]
    assert "openings[0].segment" in real["summary"]
    assert real["pieces"]["velocity"][0] == "done"


def test_old_store_copy_without_scene_outline_fails_clearly(tmp_path):
    """A vessel store whose scene.toml holds neither an outline nor a builder (edited by hand) names the outline."""
    run = tmp_path / "run"
    shutil.copytree(SIMPLIFIED, run)
    text = (run / "scene.toml").read_text().replace(
        "outline = [[0.0, -0.1], [0.05, -0.1], [0.05, 0.0], [0.03, 0.0], [0.02, 0.0], [0.0, 0.0]]", "outline = []")
    (run / "scene.toml").write_text(text)
    st = open_store(run)
    with pytest.raises(GeometryMissing, match="its scene has no geometry.outline"):
        st.outline()
    assert st.openings()[0]["normal"] is None and st.openings()[0]["segment"] == [[0.0, 0.0], [0.02, 0.0]]
