"""hemosph animate: headless GIF and PNG frames of a store, one colour scale, loud refusals."""

import subprocess
import sys

import pytest
from PIL import Image

from hemosph import testing
from hemosph.app.animate import animate


@pytest.fixture(scope="module")
def cavity_store(tmp_path_factory):
    return testing.write_synthetic_store(tmp_path_factory.mktemp("anim") / "cav", "cavity", n_samples=30,
                                         frame_every=5, n_particles=200)


def test_animate_writes_a_gif_and_png_frames_on_one_colour_scale(cavity_store, tmp_path):
    import hemosph

    n_frames = len(hemosph.open_store(cavity_store).frames())
    res = animate(cavity_store, tmp_path / "a.gif", field="speed", frames_dir=tmp_path / "png", progress=False)
    assert res["frames"] == n_frames >= 3
    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == n_frames
    assert len(list((tmp_path / "png").glob("frame-*.png"))) == n_frames
    assert res["vmax"] > res["vmin"]


def test_animate_a_sampled_field_and_a_time_window(cavity_store, tmp_path):
    res = animate(cavity_store, tmp_path / "age.gif", field="age", t0=0.05, t1=0.2, progress=False)
    assert 1 <= res["frames"] < 7


def test_animate_refuses_an_empty_window_naming_the_stored_range(cavity_store, tmp_path):
    with pytest.raises(ValueError, match="frames span"):
        animate(cavity_store, tmp_path / "x.gif", t0=50.0, t1=60.0, progress=False)


def test_animate_cli_writes_the_default_file(cavity_store):
    r = subprocess.run([sys.executable, "-m", "hemosph.app.cli", "animate", str(cavity_store), "--no-progress",
                        "--every", "2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (cavity_store.parent / "cav-speed.gif").is_file()
