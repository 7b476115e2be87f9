"""The notebooks (jupytext percent-format .py files) execute at their small size and write only below the folder
they are given (HEMOSPH_NOTEBOOK_OUT)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
EXPECTED = {
    "01_quickstart.py": ["01_quickstart/duct/manifest.json", "01_quickstart/snapshot_vectors.png",
                         "01_quickstart/particle_history.png"],
    "03_store_at_scale.py": ["03_store_at_scale/synthetic-duct/manifest.json",
                             "03_store_at_scale/synthetic-duct-compact/manifest.json"],
    "residence_time_study.py": [f"residence_time_study/{f}" for f in (
        "synthetic-duct/manifest.json", "residence_km.png", "residence_km_entry.png", "washout.png",
        "components.png", "components.csv", "residence_map.png", "residence_maps_cycles.png", "numbers.csv")],
    "shear_history_study.py": [f"shear_history_study/{f}" for f in (
        "synthetic-duct/manifest.json", "shear_sacc.png", "shear_hi.png", "shear_mean_tau_entry.png",
        "shear_joint.png", "pathlines_top_tau.png", "pathlines_top_sacc.png", "cohorts.csv", "numbers.csv")],
}


def test_every_notebook_is_listed_and_in_percent_format():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.py")) == sorted(EXPECTED)
    for name in EXPECTED:
        text = (NOTEBOOKS / name).read_text()
        assert "format_name: percent" in text and text.count("\n# %%") >= 5, name
        assert "HEMOSPH_NOTEBOOK_SMALL" in text and "HEMOSPH_NOTEBOOK_OUT" in text, name
        assert "import jupytext" not in text, name


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_runs_small(name, tmp_path):
    cwd, out = tmp_path / "cwd", tmp_path / "out"
    cwd.mkdir()
    env = {**os.environ, "HEMOSPH_NOTEBOOK_SMALL": "1", "HEMOSPH_NOTEBOOK_OUT": str(out), "MPLBACKEND": "Agg"}
    env.pop("HEMOSPH_NOTEBOOK_STORE", None)
    res = subprocess.run([sys.executable, str(NOTEBOOKS / name)], cwd=cwd, env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, f"{name} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    assert not any(cwd.iterdir()), f"{name} wrote into its working directory: {list(cwd.iterdir())}"
    for rel in EXPECTED[name]:
        assert (out / rel).is_file(), f"{name} did not write {rel}"
