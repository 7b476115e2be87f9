"""End to end: a real solver run (the hemosph_store fixture of the hemosph.app.testing plugin: the duct
with every fluid particle tracked) checked with the plugin's assertions on histories."""

import numpy as np

from hemosph.app import testing as T


def test_store_of_a_real_run_passes_the_history_assertions(hemosph_store):
    st = hemosph_store
    T.assert_ids_unique(st)
    T.assert_age_rate(st)
    T.assert_exits_have_origins(st)
    T.assert_mass_ledger(st)
    T.assert_no_wall_crossing(st)


def test_samples_follow_the_tracking_interval(hemosph_store):
    sm = hemosph_store.samples()
    assert len(sm) > 0
    ts = np.sort(sm.t.unique())
    # samples at the first step at or after each multiple of the interval (0.005 s)
    assert ts[0] == 0.0 and np.all(np.diff(ts) >= 0.005 - 1e-12) and np.all(np.diff(ts) < 0.006)
    one = hemosph_store.history([int(sm.id.iloc[0])])
    assert one.index.names == ["id", "t"] and one.index.is_monotonic_increasing


def test_particles_table_has_one_row_per_particle_ever_seen(hemosph_store):
    st = hemosph_store
    pt = st.particles()
    assert pt.id.is_unique and len(pt) > 0
    assert set(pt.origin) <= {"initial", "inlet", "outlet"}
    first = st.snapshot(0.0)
    seen = set(first.id[first.kind.astype(str).isin(["fluid", "inlet", "outlet"])])
    assert seen <= set(pt.id)
    ev = st.events()
    created = set(ev.id[ev.event == "created"])
    assert created <= set(pt.id[pt.origin != "initial"])
    assert set(pt.id[pt.origin != "initial"]) == created
    exited = pt[pt.exit_t.notna()]
    assert (exited.exit_t >= exited.birth_t).all() and (exited.exit_opening >= 0).all()
