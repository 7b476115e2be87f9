"""The notebooks (jupytext percent-format .py files) execute at their small size and write only below the folder
they are given (HEMOSPH_NOTEBOOK_OUT); notebooks/render.py turns a run into a gallery page with the prose, code,
printed output and figures of that run, and the committed gallery has a page, with figures, for every notebook."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
RENDER = NOTEBOOKS / "render.py"  # the gallery renderer, not a notebook
EXPECTED = {
    "01_quickstart.py": ["01_quickstart/duct/manifest.json", "01_quickstart/snapshot_vectors.png",
                         "01_quickstart/particle_history.png"],
    "03_store_at_scale.py": ["03_store_at_scale/synthetic-duct/manifest.json",
                             "03_store_at_scale/synthetic-duct-compact/manifest.json",
                             "03_store_at_scale/store_at_scale.png"],
    "residence_time_study.py": [f"residence_time_study/{f}" for f in (
        "synthetic-duct/manifest.json", "residence_km.png", "residence_km_entry.png", "washout.png",
        "components.png", "components.csv", "residence_map.png", "residence_maps_cycles.png", "numbers.csv")],
    "shear_history_study.py": [f"shear_history_study/{f}" for f in (
        "synthetic-duct/manifest.json", "shear_sacc.png", "shear_hi.png", "shear_mean_tau_entry.png",
        "shear_joint.png", "pathlines_top_tau.png", "pathlines_top_sacc.png", "cohorts.csv", "numbers.csv")],
}


def test_every_notebook_is_listed_and_in_percent_format():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.py") if p != RENDER) == sorted(EXPECTED)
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


def _render(args, tmp_path, **env):
    return subprocess.run([sys.executable, str(RENDER), *args], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, env={**os.environ, "MPLBACKEND": "Agg", **env})


def _images(page: Path) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", page.read_text(encoding="utf-8"))


def test_render_writes_a_page_with_this_runs_prose_code_output_and_figures(tmp_path):
    """Regression (issue 24): opened in Jupyter the notebooks showed no figures (they save PNGs, display none)
    and their prose quoted numbers of an older store.  The rendered page embeds every PNG the run wrote, and the
    'Reading the numbers' paragraph is this run's: its median residence time is the one in numbers.csv."""
    gallery, out = tmp_path / "gallery", tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k != "HEMOSPH_NOTEBOOK_STORE"}
    res = subprocess.run([sys.executable, str(RENDER), "--small", "residence_time_study", "--gallery", str(gallery),
                          "--out", str(out)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env={**env, "MPLBACKEND": "Agg"})
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    page = gallery / "residence_time_study.md"
    md = page.read_text(encoding="utf-8")
    images = _images(page)
    written = sorted(p.name for p in (out / "residence_time_study").glob("*.png"))
    assert sorted(Path(i).name for i in images) == written and len(written) >= 5
    for rel in images:
        assert (gallery / rel).is_file()
    assert "```python\nimport time" in md and "small = True, writing below" in md  # code and its output
    assert "# Residence time in the left ventricle" in md  # the markdown cells, unfenced
    numbers = pd.read_csv(out / "residence_time_study" / "numbers.csv", index_col=0)["value"]
    median = float(numbers["median residence time, inlet inflow [s]"])
    prose = md.split("**Reading the numbers** (this run: `duct`", 1)
    assert len(prose) == 2, "the prose cell's paragraph is not in the page as text"
    assert f"stays a median {median:.2f} s" in prose[1].split("<details>", 1)[0]
    assert "the small mode: numbers of no physiological meaning" in prose[1]


def test_render_stops_at_a_failing_cell_and_says_so(tmp_path):
    nb = tmp_path / "broken.py"
    nb.write_text("# %% [markdown]\n# # Broken\n\n# %%\nprint('first')\n\n# %%\nraise ValueError('cell two')\n\n"
                  "# %%\nprint('never')\n", encoding="utf-8")
    res = _render(["--execute", str(nb), "--gallery", str(tmp_path / "g"), "--out", str(tmp_path / "o")], tmp_path)
    assert res.returncode == 1
    md = (tmp_path / "g" / "broken.md").read_text(encoding="utf-8")
    assert "# Broken" in md and "first" in md and "ValueError: cell two" in md and "never" not in md
    assert "This cell failed" in md


GALLERY = NOTEBOOKS / "gallery"


def test_the_committed_gallery_has_every_notebook_with_its_figures():
    """Every notebook has a committed page whose figures exist and are small, and the READMEs point at it."""
    for name in EXPECTED:
        page = GALLERY / name.replace(".py", ".md")
        assert page.is_file(), f"no gallery page for {name}: python notebooks/render.py"
        images = _images(page)
        assert images, f"{page.name} shows no figure"
        for rel in images:
            f = GALLERY / rel
            assert f.is_file() and f.stat().st_size < 300_000, rel
        assert "(small mode)" not in page.read_text(encoding="utf-8"), f"{page.name} is a small-mode render"
    assert "gallery/" in (NOTEBOOKS / "README.md").read_text(encoding="utf-8")
    assert "notebooks/gallery" in (NOTEBOOKS.parent / "README.md").read_text(encoding="utf-8")
