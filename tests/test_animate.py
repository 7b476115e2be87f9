"""hemosph animate and analysis.animation: headless GIF and PNG frames of a store, one colour scale, loud refusals;
the short GIF (at most 60 frames and 2 MB) that hemosph report embeds."""

import subprocess
import sys

import pytest
from PIL import Image

from analysis.animation import SHORT, short_gif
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


def test_max_frames_spreads_the_frames_over_the_window_first_and_last_kept(cavity_store, tmp_path):
    import hemosph

    t = hemosph.open_store(cavity_store).frames()["t"].to_numpy()
    res = animate(cavity_store, tmp_path / "m.gif", max_frames=3, progress=False)
    assert res["frames"] == 3 and (res["t0"], res["t1"]) == (t[0], t[-1])
    with Image.open(tmp_path / "m.gif") as im:
        assert im.n_frames == 3
    with pytest.raises(ValueError, match="max_frames"):
        animate(cavity_store, tmp_path / "z.gif", max_frames=0, progress=False)


def test_short_gif_halves_its_frames_until_it_fits(cavity_store, tmp_path):
    big = short_gif(cavity_store, tmp_path / "big.gif")
    assert big["frames"] == 6 and big["field"] == "speed" and big["bytes"] == (tmp_path / "big.gif").stat().st_size
    with Image.open(tmp_path / "big.gif") as im:
        assert im.n_frames == 6 and im.size[0] == round(SHORT["width"] * SHORT["dpi"])
    # a budget the 6 frames do not fit: rendered again with 3 (half), which do
    small = short_gif(cavity_store, tmp_path / "small.gif", max_bytes=big["bytes"] - 1)
    assert small["frames"] == 3 and small["bytes"] < big["bytes"]
    with pytest.raises(ValueError, match=r"\.gif"):
        short_gif(cavity_store, tmp_path / "x.mp4")


def test_report_embeds_a_short_animation_of_the_analysed_cycle(tmp_path):
    """Issue 24: `hemosph report` shows the flow moving: one small GIF of the analysed cycle, coloured by speed."""
    import hemosph
    from analysis import report

    run = testing.write_synthetic_store(tmp_path / "duct", "duct")
    rep = report.make_report(run, tmp_path / "rep", cycle_period=0.1, pieces=["animation"], progress=False)
    assert rep.skipped == {} and rep.pieces[0].files == ["animation.gif"]
    frames = hemosph.open_store(run).frames()
    in_cycle = frames[frames["t"] <= 0.1 + 1e-9]
    with Image.open(tmp_path / "rep" / "animation.gif") as im:
        assert im.n_frames == len(in_cycle) >= 3
    md = rep.summary.read_text()
    assert "![animation](animation.gif)" in md and "coloured by speed" in md
    assert f"{len(in_cycle)} frames from t = 0 to 0.1 s" in md
    # a window without frames is skipped with its reason, and leaves no file behind
    late = report.make_report(run, tmp_path / "late", cycle_period=0.01, cycle=1, pieces=["animation"],
                              progress=False)
    assert "no frames in cycle 1" in late.skipped["animation"] and not (tmp_path / "late" / "animation.gif").exists()


def test_animate_cli_short(cavity_store, tmp_path):
    out = tmp_path / "s.gif"
    r = subprocess.run([sys.executable, "-m", "hemosph.app.cli", "animate", str(cavity_store), "--short",
                        "--max-frames", "4", "--out", str(out), "--no-progress"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "wrote 4 frames" in r.stdout
    with Image.open(out) as im:
        assert im.n_frames == 4


def test_moving_walls_are_drawn_from_each_frame_not_the_static_outline(cavity_store, tmp_path):
    """A beating chamber's outline (its geometry record) is the chamber at rest: over a moving wall it would be
    wrong at every other instant, so a scene with motion draws each frame's wall particles instead."""
    import shutil

    assert animate(cavity_store, tmp_path / "still.gif", max_frames=2, progress=False)["walls"] == "outline"
    moving = tmp_path / "moving"
    shutil.copytree(cavity_store, moving)
    scene = moving / "scene.toml"
    scene.write_text(scene.read_text() + '\n[motion]\nlaw = "lv"\nperiod = 0.8\n')
    res = animate(moving, tmp_path / "moving.gif", max_frames=2, progress=False)
    assert res["walls"] == "particles" and res["frames"] == 2
