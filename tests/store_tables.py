"""Every table of a store in a canonical row order, shared by the tests that compare a resumed or repaired
store with an uninterrupted run (tests/test_resume.py, tests/test_store_integrity.py)."""

import pandas as pd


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
