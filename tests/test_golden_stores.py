"""Bit-identical results across refactors: short runs of every built-in scene against committed digests
(tests/golden/golden.py wrote them before the layered-package change; see its docstring)."""

import json

import pytest
from golden import golden

EXPECTED = json.loads(golden.HASHES.read_text(encoding="utf-8"))


@pytest.mark.parametrize("name", sorted(golden.RUNS))
def test_golden_store_is_bit_identical(name, tmp_path, compiled):
    got = golden.run_all(tmp_path, [name])[name]
    want = EXPECTED[name]
    for table, columns in want.items():
        assert table in got, f"{name}: table {table} missing"
        assert got[table].get("_rows") == columns.get("_rows"), f"{name}/{table}: row count changed"
        changed = sorted(c for c, h in columns.items() if got[table].get(c) != h)
        assert not changed, f"{name}/{table}: columns no longer bit-identical: {changed}"
