"""Every table of a store in a canonical row order, shared by the tests that compare a resumed or repaired
store with an uninterrupted run (tests/test_resume.py, tests/test_store_integrity.py)."""

import pandas as pd
import pytest

from hemosph.physics._numba import get_threads, set_threads


@pytest.fixture(autouse=True, scope="module")
def keep_threads():
    """The worker-thread count as it was before the module's tests (imported by a test module, it applies to it)."""
    n = get_threads()
    yield
    set_threads(n)


def sorted_rows(df, keys):
    """``df`` sorted by ``keys`` (stable, fresh index); an empty frame as it is."""
    return df if df.empty else df.sort_values(keys, kind="stable", ignore_index=True)


def store_tables(st):
    """Every table of a store, in a canonical row order (globals without the wall-clock column)."""
    ev = st.events()
    return {"samples": sorted_rows(st.samples(), ["id", "step"]),
            "events": sorted_rows(ev, ["id", "step", "event", *(["region"] if "region" in ev else [])]),
            "frames": pd.concat([st.frame(s) for s in st.frames().step], ignore_index=True),
            "globals": st.globals().drop(columns=["wall_s"]),
            "particles": sorted_rows(st.particles(), ["id"])}


def assert_finished_like(st, reference: dict, what: str) -> None:
    """A finished store whose tables equal ``reference`` (from :func:`store_tables` of an uninterrupted run) row
    for row and bit for bit, with no sample twice; ``what`` names the trial in a failure."""
    assert st.status == "finished", what
    got = store_tables(st)
    assert not got["samples"].duplicated(["id", "step"]).any(), what
    for name, want in reference.items():
        pd.testing.assert_frame_equal(got[name], want, check_exact=True, check_categorical=False,
                                      obj=f"{name} {what}")
