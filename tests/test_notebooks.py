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
    "02_residence_and_shear.py": ["02_residence_and_shear/synthetic-duct/manifest.json",
                                  "02_residence_and_shear/residence_km.png", "02_residence_and_shear/washout.png",
                                  "02_residence_and_shear/residence_map.png", "02_residence_and_shear/shear_sacc.png",
                                  "02_residence_and_shear/shear_hi.png", "02_residence_and_shear/shear_joint.png"],
    "03_store_at_scale.py": ["03_store_at_scale/synthetic-duct/manifest.json",
                             "03_store_at_scale/synthetic-duct-compact/manifest.json"],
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
