"""Tests of analysis.pathlines on synthetic stores (hemosph.app.testing.write_synthetic_store).

The synthetic duct is plug flow at U = 0.1 m/s through [0, L] x [0, H] = [0, 10 mm] x [0, 2 mm]: a particle
moves as x(t) = birth_x + U (t - birth_t) at constant y = birth_y, is inside from x >= 0 (entered) to
x >= L (exited); samples every 0.005 s (10 steps of 5e-4 s), a frame every 0.05 s, last sample at 0.195 s.
The synthetic cavity is a differential rotation about (0.5, 0.5): every particle keeps its radius.
"""

import math

import numpy as np
import pytest

from analysis import pathlines as P
from hemosph.app import testing as T
from hemosph.io.store import open_store

L, H, U = 0.01, 0.002, 0.1
DXP = 0.0004  # lattice spacing of the synthetic duct
INTERVAL = 0.005  # s between samples
T_LAST = 0.195


@pytest.fixture(scope="module")
def duct(tmp_path_factory):
    return open_store(T.write_synthetic_store(tmp_path_factory.mktemp("duct") / "run", "duct"))


@pytest.fixture(scope="module")
def cavity(tmp_path_factory):
    return open_store(T.write_synthetic_store(tmp_path_factory.mktemp("cav") / "run", "cavity", n_particles=200))


def known_x(store, i, t):
    """Plug-flow position of particle ``i`` at ``t`` from its birth record (not from the samples)."""
    b = store.particles().set_index("id").loc[i]
    return b["birth_x"] + U * (t - b["birth_t"]), b["birth_y"]


def check_plug_path(store, path, t_first_min):
    """The path is the analytic one, starts at its first inside sample and stops before the outlet."""
    i = int(path["id"].iloc[0])
    t = path["t"].to_numpy()
    xk, yk = known_x(store, i, t)
    assert np.allclose(path["x"], xk, atol=1e-12) and np.allclose(path["y"], yk, atol=1e-12)
    assert np.allclose(np.diff(t), INTERVAL)  # consecutive samples, no gap
    x = path["x"].to_numpy()
    assert np.all((x >= -1e-12) & (x < L - 1e-12))  # inside the duct on every sample
    assert t[0] >= t_first_min - 1e-12
    # first sample: the particle was outside (or not yet released) one sample earlier
    x_before, _ = known_x(store, i, t[0] - INTERVAL)
    assert x_before < 0.0 or t[0] - INTERVAL < t_first_min - 1e-12
    # last sample: the next one would be at or beyond the outlet, or the store ends
    x_after, _ = known_x(store, i, t[-1] + INTERVAL)
    assert x_after >= L - 1e-12 or t[-1] == pytest.approx(T_LAST)


def test_explicit_id_entering_and_leaving(duct):
    ev = duct.events()
    i = 200
    t_in = float(ev[(ev["id"] == i) & (ev["event"] == "entered")]["t"].iloc[0])
    t_out = float(ev[(ev["id"] == i) & (ev["event"] == "exited")]["t"].iloc[0])
    paths = P.pathlines(duct, [i])
    assert list(paths.columns[:5]) == ["id", "t", "step", "x", "y"]
    # the history holds inlet-buffer and outlet-buffer samples; the path only the inside ones
    hist = duct.history([i])
    assert len(hist) > len(paths)
    check_plug_path(duct, paths, -np.inf)
    assert paths["t"].iloc[0] == pytest.approx(t_in)  # 0.01 s: entry at x = 0 on a sample
    assert paths["t"].iloc[-1] == pytest.approx(t_out - INTERVAL)  # last sample before the exit (0.11 s)
    assert paths["x"].iloc[0] == pytest.approx(0.0, abs=1e-12)
    assert paths["x"].iloc[-1] == pytest.approx(L - U * INTERVAL)


def test_include_exit_appends_the_exit_event(duct):
    paths = P.pathlines(duct, [200], include_exit=True)
    last = paths.iloc[-1]
    assert bool(last["exit"]) and not paths["exit"].iloc[:-1].any()
    assert last["t"] == pytest.approx(0.11) and last["x"] == pytest.approx(L)
    assert last["age"] == pytest.approx(0.11 - 0.01)  # residence time from the entry at 0.01 s
    # a particle still inside at the end has no exit row, and its path runs to the last sample
    ev = duct.events()
    entered = set(ev.loc[ev["event"] == "entered", "id"])
    still = sorted(entered - set(ev.loc[ev["event"] == "exited", "id"]))
    inside = P.pathlines(duct, still[:3], include_exit=True)
    assert inside["id"].nunique() == 3 and not inside["exit"].any()
    assert np.allclose(inside.groupby("id")["t"].max(), T_LAST)


def test_release_points_from_snapshot_follow_until_exit(duct):
    points = np.array([[0.002, 0.001], [0.005, 0.0003], [0.0081, 0.0017]])
    sel = P.nearest_ids(duct, points, 0.05)
    assert (sel["t0"] == 0.05).all()
    assert (sel["distance"] <= DXP / math.sqrt(2) + 1e-12).all()  # on a dx lattice
    paths = P.release_pathlines(duct, points, 0.05)
    assert sorted(paths["release"].unique()) == [0, 1, 2]
    for r, path in paths.groupby("release"):
        i = int(sel.loc[sel["release"] == r, "id"].iloc[0])
        assert (path["id"] == i).all()
        check_plug_path(duct, path, 0.05)
        assert path["t"].iloc[0] == pytest.approx(0.05)
        assert path["t_since_release"].iloc[0] == pytest.approx(0.0)
        # leaves after (L - x0) / U
        x0 = sel.loc[sel["release"] == r, "x0"].iloc[0]
        assert path["t"].iloc[-1] + INTERVAL >= 0.05 + (L - x0) / U - 1e-12
    # samples at the same time pick the same particles
    same = P.nearest_ids(duct, points, 0.05, source="samples")
    assert list(same["id"]) == list(sel["id"])
    with pytest.raises(ValueError, match="no fluid particle within"):
        P.nearest_ids(duct, [[0.02, 0.001]], 0.05, max_distance=0.001)
    with pytest.raises(ValueError, match="source"):
        P.nearest_ids(duct, points, 0.05, source="frames")


def test_release_from_samples_between_frames(duct):
    # t = 0.072 -> sample time 0.07 (frames are at 0.05 and 0.1 only)
    sel = P.nearest_ids(duct, [[0.003, 0.001]], 0.072, source="samples")
    assert sel["t0"].iloc[0] == pytest.approx(0.07)
    x, y = known_x(duct, int(sel["id"].iloc[0]), 0.07)
    assert math.hypot(x - 0.003, y - 0.001) <= DXP / math.sqrt(2) + 1e-12


def test_cohort_entered_in_a_window(duct):
    ids = P.cohort_ids(duct, 0.02, 0.04)
    # lattice columns enter every dx / U = 0.004 s, at (k - 1/2) 0.004 s: k = 6..10 fall in [0.02, 0.04)
    assert ids.size == 5 * 5
    paths = P.pathlines(duct, ids)
    assert paths["id"].nunique() == ids.size
    for _, path in paths.groupby("id"):
        check_plug_path(duct, path, -np.inf)
        assert 0.02 <= path["t"].iloc[0] < 0.04 + INTERVAL
        assert path["x"].iloc[0] < U * INTERVAL  # first inside sample, within one sample of the inlet
    # created (in the buffer) is earlier than entered: the window picks other columns
    assert set(P.cohort_ids(duct, 0.02, 0.04, event="created")) != set(ids)


def test_t_end_and_exit_times(duct):
    paths = P.pathlines(duct, [200], t_end=0.05)
    assert paths["t"].max() == pytest.approx(0.05)
    ex = P.exit_times(duct, [200, 440])
    assert ex[200] == pytest.approx(0.11) and np.isnan(ex[440])
    assert np.isnan(P.exit_times(duct, [200], after=0.2)[200])


def test_inside_mask_agrees_with_the_testing_plugin(duct):
    s = duct.samples(columns=["id", "step", "t", "x", "y"])
    mine = P.inside_mask(duct, s["id"].to_numpy(), s["step"].to_numpy())
    assert np.array_equal(mine, T.fluid_sample_mask(duct, s))
    x = s["x"].to_numpy()
    assert np.all((x[mine] >= -1e-12) & (x[mine] < L))


def test_cavity_pathlines_are_circles_over_the_whole_run(cavity):
    sel = P.nearest_ids(cavity, [[0.7, 0.5], [0.5, 0.2]], 0.0)
    paths = P.release_pathlines(cavity, [[0.7, 0.5], [0.5, 0.2]], 0.0)
    n_samples = cavity.frames().shape[0] * 10
    for r, path in paths.groupby("release"):
        assert len(path) == n_samples  # never leaves
        rad = np.hypot(path["x"] - 0.5, path["y"] - 0.5)
        assert np.ptp(rad) < 1e-12
        assert rad.iloc[0] == pytest.approx(math.hypot(sel["x0"].iloc[r] - 0.5, sel["y0"].iloc[r] - 0.5))
    assert np.allclose(P.outline(cavity), [[0, 0], [1, 0], [1, 1], [0, 1]])


def test_outline_of_the_duct_scene(duct):
    assert np.allclose(P.outline(duct), [[0, 0], [L, 0], [L, H], [0, H]])
    assert np.allclose(P.outline(duct), T.fluid_region(duct))


@pytest.mark.parametrize("colour_by", ["t", "age", "tau", "t_since_release"])
def test_pathline_figure(duct, tmp_path, colour_by):
    paths = P.release_pathlines(duct, [[0.002, 0.001], [0.001, 0.0003]], 0.05, include_exit=True)
    out = P.pathline_figure(paths, tmp_path / "p" / f"{colour_by}.png", colour_by=colour_by,
                            outline=P.outline(duct), title="pathlines")
    assert out.is_file() and out.stat().st_size > 1000


def test_segments_carry_the_mean_colour_and_never_join_two_particles(duct):
    paths = P.pathlines(duct, [200, 201])
    segs, vals = P._segments(paths, "t")
    n = paths.groupby("id").size()
    assert len(segs) == int((n - 1).sum())
    assert np.allclose(vals, paths.groupby("id")["t"].apply(lambda t: 0.5 * (t.values[1:] + t.values[:-1])).explode()
                       .astype(float).to_numpy())
    with pytest.raises(KeyError, match="no column"):
        P.pathline_figure(paths, "unused.png", colour_by="nope")
    with pytest.raises(ValueError, match="label"):
        P.pathline_figure(paths, "unused.png", colour_by="p")


def test_include_exit_on_a_store_without_events_regression(tmp_path):
    """Bug: pathlines(..., include_exit=True) raised KeyError 'event' on a store with no events table."""
    store = open_store(T.write_synthetic_store(tmp_path / "cav", "cavity", n_particles=50, n_samples=6))
    ids = store.particles()["id"].to_numpy()[:3]
    paths = P.pathlines(store, ids, include_exit=True)
    assert not paths["exit"].any() and set(paths["id"]) == set(ids)
