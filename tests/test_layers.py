"""The layers' promises that import-linter cannot see: importing hemosph and the analysis, and reading a
store with them, load no numba (issue 20); the engine's public names still resolve."""

import json
import subprocess
import sys

from hemosph import testing

READER = r"""
import json, sys
import hemosph
import analysis.fields, analysis.ftle, analysis.pathlines, analysis.report, analysis.residence
import analysis.residence_eulerian, analysis.shear, analysis.vortex, analysis.wall_shear
store = hemosph.open_store(sys.argv[1])
store.samples(); store.frames(); store.particles(); store.globals(); store.outline()
analysis.residence.residence_times(store)
print(json.dumps(sorted(m for m in sys.modules if m == "numba" or m.startswith("numba."))))
"""


def test_reading_a_store_and_importing_the_analysis_load_no_numba(tmp_path):
    run = testing.write_synthetic_store(tmp_path / "duct", "duct", n_samples=10)
    r = subprocess.run([sys.executable, "-c", READER, str(run)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.splitlines()[-1]) == []


def test_public_names_resolve_lazily():
    code = ("import sys, hemosph; assert 'numba' not in sys.modules; "
            "assert callable(hemosph.simulate) and callable(hemosph.load_scene) and hemosph.Simulation; "
            "from hemosph import testing; assert 'pytest' not in sys.modules; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
