"""Cohorts of tracked particles (tracking.select = entered / region / random) and region events, on short
runs of the duct (the hemosph_store fixture's lattice): exactly the right ids appear in the samples."""

import numpy as np
import pytest

import hemosph
from hemosph.config.scene import SceneError
from hemosph.physics._numba import get_threads, set_threads
from hemosph.setup.particles import Kind
from hemosph.setup.polygons import points_in_polygon

# one thread: results do not depend on it, and on a shared 2-core machine it is much the fastest
BASE = {"numerics.dx": 0.0003, "numerics.threads": 1, "tracking.interval": 0.002, "output.frame_interval": 0.01,
        "output.globals_interval": 0.002}
T_END = 0.04  # the inflow ramps up over 0.05 s: about 30 inlet entries by then
TRI = [[0.002, 0.0002], [0.007, 0.0002], [0.0045, 0.0018]]


@pytest.fixture(autouse=True, scope="module")
def _keep_threads():
    n = get_threads()
    yield
    set_threads(n)


def run(tmp_path, name, t_end=T_END, **ov):
    scene = hemosph.load_scene("duct", {**BASE, **ov})
    hemosph.simulate(scene, out=tmp_path / name, t_end=t_end, progress=False)
    return scene, hemosph.open_store(tmp_path / name)


def inlet_entries(scene, store):
    """The 'entered' events at the inlet: id, t, x, y."""
    sim = hemosph.Simulation(scene)
    inlets = [op.index for op in sim.openings if op.kind == Kind.inlet]
    ev = store.events()
    return ev[(ev.event == "entered") & ev.opening.isin(inlets)]


def initial_fluid(store):
    f0 = store.frame(0)
    return f0[f0.kind.astype(str) == "fluid"]


def sample_ids(store):
    return set(store.samples(columns=["id"]).id)


def test_entered_window_tracks_exactly_the_particles_entering_in_it(tmp_path):
    w = [0.025, 0.035]
    scene, st = run(tmp_path, "entered", **{"tracking.select": "entered", "tracking.window": w})
    ent = inlet_entries(scene, st)
    inside = ent[(ent.t >= w[0]) & (ent.t <= w[1])]
    assert len(inside) >= 6 and (ent.t < w[0]).any() and (ent.t > w[1]).any()  # the window cuts the entries
    sm = st.samples()
    assert set(sm.id) == set(inside.id)
    # followed from the entry on: the age is the time since the entry
    first = sm.sort_values("step").groupby("id").first()
    t_in = inside.groupby("id").t.min()
    np.testing.assert_allclose(first.age, first.t - t_in.loc[first.index], rtol=0, atol=1e-12)
    assert not sm.duplicated(["id", "step"]).any()


def test_region_at_start_tracks_the_fluid_seeded_in_a_box(tmp_path):
    box = [0.003, 0.006, 0.0005, 0.0015]
    _, st = run(tmp_path, "box", **{"tracking.select": "region", "tracking.region": box})
    f0 = initial_fluid(st)
    inbox = f0[(f0.x >= box[0]) & (f0.x <= box[1]) & (f0.y >= box[2]) & (f0.y <= box[3])]
    assert 10 < len(inbox) < len(f0)
    assert sample_ids(st) == set(inbox.id)
    assert st.samples().groupby("t").id.count().eq(len(inbox)).all()  # all of them at every sample time


def test_region_at_entry_tracks_the_entries_through_part_of_the_inlet(tmp_path):
    box = [-0.001, 0.001, 0.0, 0.001]  # the lower half of the inlet
    scene, st = run(tmp_path, "entry", **{"tracking.select": "region", "tracking.region": box,
                                          "tracking.region_at": "entry"})
    ent = inlet_entries(scene, st)
    low = ent[(ent.x >= box[0]) & (ent.x <= box[1]) & (ent.y >= box[2]) & (ent.y <= box[3])]
    assert len(low) >= 3 and len(low) < len(ent)
    assert sample_ids(st) == set(low.id)


def test_random_cohort_draws_n_of_the_initial_fluid_in_a_polygon(tmp_path):
    ov = {"tracking.select": "random", "tracking.n": 25, "tracking.seed": 7, "tracking.region": TRI}
    _, st = run(tmp_path, "random", t_end=0.01, **ov)
    f0 = initial_fluid(st)
    pool = np.sort(f0.id[points_in_polygon(f0.x.to_numpy(), f0.y.to_numpy(), np.array(TRI))].to_numpy())
    assert pool.size > 25
    expected = set(np.random.default_rng(7).choice(pool, 25, replace=False).tolist())
    assert sample_ids(st) == expected
    scene = hemosph.load_scene("duct", {**BASE, **ov, "tracking.n": pool.size + 1})
    with pytest.raises(SceneError, match="tracking.n"):
        hemosph.Simulation(scene)


def test_region_events_follow_every_crossing(tmp_path):
    regions = {"mid": [0.004, 0.0045, 0.0, 0.002], "tri": TRI}
    # samples at every step: the membership can be rebuilt from them step by step
    scene, st = run(tmp_path, "regions", t_end=0.02, **{"tracking.select": "all", "tracking.interval": 1e-6,
                                                        "tracking.regions": regions})
    sm = st.samples(columns=["id", "step", "x", "y"])
    steps = np.sort(sm.step.unique())
    assert np.all(np.diff(steps) == 1)  # one sample per step
    ev = st.events()
    rev = ev[ev.event.isin(["region_entered", "region_left"])]
    assert set(rev.region) == {"mid", "tri"} and (rev.opening == -1).all()
    assert (ev[~ev.event.isin(["region_entered", "region_left"])].region == "").all()
    for name, shape in regions.items():
        if len(shape) == 4:
            inside = ((sm.x >= shape[0]) & (sm.x <= shape[1]) & (sm.y >= shape[2]) & (sm.y <= shape[3])).to_numpy()
        else:
            inside = points_in_polygon(sm.x.to_numpy(), sm.y.to_numpy(), np.array(shape))
        members = {s: set() for s in steps}
        for s, i in zip(sm.step.to_numpy()[inside], sm.id.to_numpy()[inside]):
            members[s].add(int(i))
        expect = []
        prev = set()
        for s in steps:
            now = members[s]
            expect += [(i, s, "region_entered") for i in now - prev] + [(i, s, "region_left") for i in prev - now]
            prev = now
        got = rev[rev.region == name]
        got = sorted(zip(got.id.astype(int), got.step.astype(int), got.event))
        assert got == sorted(expect), name
        assert any(e == "region_left" for _, _, e in got) and any(s > 0 for _, s, e in got if e == "region_entered")


def test_cohort_keys_are_validated_with_their_dotted_names():
    bad = [({"tracking.select": "region"}, "tracking.region"),
           ({"tracking.select": "entered", "tracking.window": [0.2, 0.1]}, "tracking.window"),
           ({"tracking.select": "all", "tracking.window": [0.0, 0.1]}, "tracking.window"),
           ({"tracking.select": "random"}, "tracking.n"),
           ({"tracking.select": "all", "tracking.n": 3}, "tracking.n"),
           ({"tracking.select": "all", "tracking.region": [0, 1, 0]}, "tracking.region"),
           ({"tracking.select": "all", "tracking.regions": {"a": [1, 0, 0, 1]}}, "tracking.regions.a"),
           ({"tracking.regions": {"a": [0, 1, 0, 1]}}, "tracking.regions")]
    for ov, key in bad:
        with pytest.raises(SceneError, match=key.replace(".", r"\.")):
            hemosph.load_scene("duct", {**BASE, **ov})
    with pytest.raises(SceneError, match="no inlet"):
        hemosph.Simulation(hemosph.load_scene("cavity", {"numerics.dx": 0.05, "tracking.select": "entered"}))
