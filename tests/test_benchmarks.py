"""The benchmark scripts' result rows fit their CSV headers (they run outside make test)."""

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name):
    sys.path.insert(0, str(BENCH))  # the scripts import their sibling _machine
    try:
        spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    finally:
        sys.path.remove(str(BENCH))


def test_throughput_row_has_a_column_for_every_solver_timer(compiled):
    """Regression: the solver gained a "shear" timer and `make bench` died writing throughput.csv."""
    tp = _load("throughput")
    row = tp.measure(10, 2, warm=1)
    assert set(row) | {"date", "commit", "cpu", "threads"} <= set(tp.FIELDS), set(row) - set(tp.FIELDS)
