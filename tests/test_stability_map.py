"""validation/stability_map.py: the classification of a run (every class and every boundary), the CSV
round trip and the report built from the CSV alone.  No solver runs."""

import importlib.util
import math
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "validation" / "stability_map.py"
_spec = importlib.util.spec_from_file_location("stability_map", SCRIPT)
S = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(S)
classify = S.classify

OK_PAIR = 0.9  # a regular lattice: no disorder
LOW = 0.001  # 0.1 %: accurate


@pytest.mark.parametrize("guard", ["non_finite", "density", "error", "clumping"])
def test_blow_up_guards(guard):
    assert classify(guard, False, LOW, OK_PAIR) == "blow-up"


def test_blow_up_non_finite_wins_over_everything():
    assert classify(None, True, LOW, OK_PAIR) == "blow-up"
    assert classify("penetration", True, 0.5, 0.0) == "blow-up"
    assert classify(None, False, math.nan, OK_PAIR) == "blow-up"


def test_penetration_before_disorder_and_compressibility():
    assert classify("penetration", False, LOW, OK_PAIR) == "wall penetration"
    assert classify("penetration", False, 0.1, 0.01) == "wall penetration"


def test_disorder_boundary():
    assert classify(None, False, LOW, 0.4999) == "particle disorder"
    assert classify(None, False, LOW, 0.5) == "stable and accurate"  # "below 0.5 dx" is strict
    assert classify(None, False, 0.2, 0.1) == "particle disorder"  # disorder before compressibility


def test_compressibility_boundaries():
    assert classify(None, False, 0.0301, OK_PAIR) == "compressibility error >3%"
    assert classify(None, False, 0.03, OK_PAIR) == "compressibility error 1-3%"  # "above 3 %" is strict
    assert classify(None, False, 0.0101, OK_PAIR) == "compressibility error 1-3%"
    assert classify(None, False, 0.01, OK_PAIR) == "stable and accurate"
    assert classify(None, False, 0.0, math.inf) == "stable and accurate"  # no pair measured
    assert classify("", False, 0.0099, OK_PAIR) == "stable and accurate"  # guard read back from the CSV


def test_every_class_reachable_and_known():
    got = {classify("density", False, LOW, OK_PAIR), classify("penetration", False, LOW, OK_PAIR),
           classify(None, False, LOW, 0.1), classify(None, False, 0.05, OK_PAIR),
           classify(None, False, 0.02, OK_PAIR), classify(None, False, LOW, OK_PAIR)}
    assert got == set(S.CLASSES)


def test_step_limits_scaled_together():
    ov = S.overrides_for("cavity", "paper", 0.05, 5.0, 1.5, 4.0)
    assert ov["numerics.cfl"] == pytest.approx(0.375)
    assert ov["numerics.force_factor"] == pytest.approx(0.375)
    assert ov["numerics.visc_factor"] == pytest.approx(0.1875)
    assert ov["numerics.eos"] == "absolute" and ov["numerics.threads"] == 1


def _row(scene, form, dx, c, f, klass, steps=100):
    return {"scene": scene, "formulation": form, "dx": dx, "c_factor": c, "dt_factor": f, "klass": klass,
            "status": "finished", "guard": "", "t_reached": 4.0, "steps": steps, "wall_s": 1.0, "max_drho": 0.005,
            "min_pair_dx": 0.8}


def test_csv_round_trip_and_cheapest_safe(tmp_path, monkeypatch):
    path = tmp_path / "s.csv"
    rows = [_row("cavity", "relative+morris", 0.05, 10.0, 1.0, "stable and accurate", 2560),
            _row("cavity", "relative+morris", 1 / 30, 10.0, 1.0, "stable and accurate", 3840),
            _row("cavity", "relative+morris", 0.05, 5.0, 1.0, "stable and accurate", 1280),
            _row("cavity", "relative+morris", 1 / 30, 5.0, 1.0, "compressibility error 1-3%", 1920),
            _row("cavity", "relative+morris", 0.05, 10.0, 2.0, "stable and accurate", 1280),
            _row("cavity", "relative+morris", 1 / 30, 10.0, 2.0, "stable and accurate", 1920)]
    for r in rows:
        S.append_row(r, path)
    back = S.read_rows(path)
    assert len(back) == 6 and {S.key_of(r) for r in back} == {S.key_of(r) for r in rows}
    safe, dxs = S.cheapest_safe(back, "cavity", "relative+morris")
    assert len(dxs) == 2
    assert [(c, f) for _, c, f, _ in safe] == [(10.0, 2.0), (10.0, 1.0)]  # c = 5 fails at the fine dx
    monkeypatch.setattr(S, "OUT", tmp_path)
    md = S.report(back, "test").read_text()
    assert "c/U = 10, f = 2" in md
    assert (tmp_path / "cavity_relative+morris.png").stat().st_size > 0
