"""The geometry record of a run: the domain and its openings as the run had them, for readers of the store.

Contract
--------
A store holds its geometry record in ``RUN/geometry.json``, listed in the manifest as ``"geometry":
"geometry.json"`` and written atomically at run start (:meth:`hemosph.io.store.Recorder.write_geometry`,
called by ``hemosph.app.simulate`` with :func:`geometry_record` of the solver's layout).  It is a JSON object:

* ``geometry_version`` (:data:`GEOMETRY_VERSION`), ``source`` (``"run"``: what the solver built; see below
  for the others), ``scene_type`` (``cavity``, ``channel``, ``vessel``), ``units`` (:data:`UNITS`: the unit
  of each kind of number below; the inflow law's in :data:`hemosph.config.inflow.LAW_UNITS`);
* ``outline``: the fluid region's closed polygon ``[[x, y], ...]`` [m], counter-clockwise for a vessel
  (null: not known); ``period_x``: the period along x [m] (0: none; a channel is periodic in x and its
  outline is the box ``[0, L] x [0, H]``);
* ``openings``: one object per opening, by ``index`` (the events' ``opening`` column): ``kind``
  (``inlet`` or ``outlet``), ``name`` (the scene table it comes from), ``segment`` ``[[x0, y0], [x1, y1]]``
  [m], ``normal`` (unit, into the fluid), ``width`` [m], ``layers`` (buffer rows) and ``dx`` [m]; an inlet
  has ``profile`` and ``law`` (the inflow law: ``waveform``, ``u_peak``, ``period``, ``t_table``,
  ``u_table``, ``ramp``; :func:`hemosph.config.inflow.law_from` makes it callable by
  :func:`~hemosph.config.inflow.inlet_speed`), an outlet ``pressure`` [Pa] and ``inflow`` (``static`` or
  ``total``).

A store without the record (written before it existed, or by hand) is read through :func:`from_scene`:
the same object derived from its scene.toml, which is data (``source = "scene.toml"``).  What scene.toml
cannot tell is null and named in ``missing`` ({what: why}, e.g. the outline of a scene whose
``geometry.builder`` made it); :func:`require` raises :class:`GeometryMissing` naming it.  Readers
never run the geometry builder or the solver.  Opening numbers of a vessel scene without the record are
the solver's: the ``[inlet]`` is opening 0, the ``[outlet]`` opening 1.

This module is plain data (json, numpy); the layout objects :func:`geometry_record` reads are duck-typed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from hemosph.config.inflow import LAW_KEYS, law_dict, law_from
from hemosph.config.kinds import KIND_NAMES

__all__ = ["GEOMETRY_FILE", "GEOMETRY_VERSION", "UNITS", "GeometryMissing", "geometry_record", "from_scene",
           "check", "require", "outline", "openings", "inlets", "segment", "width"]

GEOMETRY_FILE = "geometry.json"
GEOMETRY_VERSION = 1
UNITS = {"outline": "m", "period_x": "m", "segment": "m", "normal": "1", "width": "m", "dx": "m", "layers": "1",
         "pressure": "Pa"}
VESSEL_OPENINGS = ((0, "inlet"), (1, "outlet"))  # a vessel scene's openings: index, kind (= its scene table)
_OPENING_KINDS = ("inlet", "outlet")


class GeometryMissing(LookupError):
    """The store does not record a piece of geometry a reader asked for (the message names it and says why)."""

    def __str__(self) -> str:  # LookupError would show the repr of the message
        return str(self.args[0]) if self.args else ""


def _points(a) -> list[list[float]]:
    return [[float(x), float(y)] for x, y in np.asarray(a, dtype=np.float64).reshape(-1, 2)]


def _box(scene_type: str, length: float, height: float) -> list[list[float]] | None:
    """The fluid box of a cavity ([0, L]^2) or channel ([0, L] x [0, H], H = L when 0)."""
    if scene_type == "cavity":
        return _points([[0.0, 0.0], [length, 0.0], [length, length], [0.0, length]])
    if scene_type == "channel":
        h = height or length
        return _points([[0.0, 0.0], [length, 0.0], [length, h], [0.0, h]])
    return None


# ------------------------------------------------------------------------------------------ from a run
def _opening_record(op, scene) -> dict:
    kind = KIND_NAMES[int(op.kind)]
    p0 = np.asarray(op.p0, dtype=np.float64)
    t = np.asarray(op.t, dtype=np.float64)
    rec = {"index": int(op.index), "kind": kind, "name": kind, "segment": _points([p0, p0 + float(op.width) * t]),
           "normal": [float(v) for v in op.n], "width": float(op.width), "layers": int(op.layers),
           "dx": float(op.dx)}
    if kind == "inlet":
        rec.update(profile=str(op.profile), law=law_dict(scene.inlet))
    elif kind == "outlet":
        rec.update(pressure=float(op.pressure), inflow=str(op.inflow))
    return rec


def geometry_record(scene, layout, openings) -> dict:
    """The record of a run: ``scene`` (a :class:`hemosph.config.scene.Scene`), the solver's ``layout`` (its
    ``outline`` for a vessel, ``period_x``) and ``openings`` (objects with ``kind, index, p0, t, n, width,
    layers, dx`` and ``profile`` or ``pressure, inflow``, as :class:`hemosph.setup.openings.Opening`)."""
    st = str(scene.scene.type)
    ol = getattr(layout, "outline", None)
    rec = {"geometry_version": GEOMETRY_VERSION, "source": "run", "scene_type": st, "units": dict(UNITS),
           "outline": _points(ol) if ol is not None else _box(st, scene.geometry.length, scene.geometry.height),
           "period_x": float(getattr(layout, "period_x", 0.0) or 0.0),
           "openings": [_opening_record(op, scene) for op in sorted(openings, key=lambda o: int(o.index))]}
    check(rec)
    return rec


# ------------------------------------------------------------------------------------ from scene.toml
def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return poly if area2 >= 0 else poly[::-1]


def _inward_normal(poly: np.ndarray, seg: np.ndarray, tol: float) -> list[float] | None:
    """The unit normal into the fluid of ``seg``, an edge of ``poly`` (the left side of the counter-clockwise
    edge), or None when it is not an edge."""
    ccw = _ccw(poly)
    n = len(ccw)
    for i in range(n):
        a, b = ccw[i], ccw[(i + 1) % n]
        if (np.allclose(a, seg[0], atol=tol) and np.allclose(b, seg[1], atol=tol)) or (
                np.allclose(a, seg[1], atol=tol) and np.allclose(b, seg[0], atol=tol)):
            t = (b - a) / np.hypot(*(b - a))
            return [float(-t[1]) + 0.0, float(t[0]) + 0.0]  # + 0.0: no negative zero
    return None


def from_scene(scene: Mapping, *, source: str = "scene.toml") -> dict:
    """The record derived from a resolved scene (scene.toml as a dict; tables or keys it lacks take the
    defaults of :class:`hemosph.config.scene.Scene`): the outline, the vessel's openings and their laws;
    what the scene cannot tell is null and named in ``missing`` ({what: why})."""
    from hemosph.config.scene import Geometry, Outlet

    geo_default, outlet_default = Geometry(), Outlet()
    info, geo = scene.get("scene", {}), scene.get("geometry", {})
    st = str(info.get("type", ""))
    num = scene.get("numerics", {})
    dx = float(num["dx"]) if "dx" in num else None
    missing: dict[str, str] = {}  # what the scene cannot tell -> why
    builder = str(geo.get("builder", "") or "")
    if geo.get("outline"):
        ol = _points(geo["outline"])
    else:
        ol = _box(st, float(geo.get("length", geo_default.length)), float(geo.get("height", geo_default.height)))
    if ol is None and st == "vessel":
        missing["outline"] = (f"its scene took the outline from the geometry builder {builder!r}; scene.toml "
                              "does not hold it" if builder else "its scene has no geometry.outline")
    ops = []
    if st == "vessel":
        tol = 1e-9 + 1e-6 * (dx or 0.0)
        for index, kind in VESSEL_OPENINGS:
            tab = scene.get(kind, {})
            rec = {"index": index, "kind": kind, "name": kind, "segment": None, "normal": None, "width": None,
                   "layers": None, "dx": dx}
            seg = tab.get("segment") or None
            if seg:
                s = np.asarray(seg, dtype=np.float64).reshape(2, 2)
                rec["segment"] = _points(s)
                rec["width"] = float(np.hypot(*(s[1] - s[0])))
                if ol is not None:
                    rec["normal"] = _inward_normal(np.asarray(ol), s, tol)
            else:
                missing[f"openings[{index}].segment"] = (
                    f"its scene took the {kind}'s segment from the geometry builder {builder!r}; scene.toml does not "
                    "hold it" if builder else f"its scene has no {kind}.segment")
            if kind == "inlet":
                rec.update(profile=str(tab.get("profile", "uniform")), law=law_dict(law_from(tab)))
            else:
                rec.update(pressure=float(tab.get("pressure", outlet_default.pressure)),
                           inflow=str(tab.get("inflow", outlet_default.inflow)))
            ops.append(rec)
    period_x = float(geo.get("length", geo_default.length)) if st == "channel" else 0.0
    rec = {"geometry_version": GEOMETRY_VERSION, "source": source, "scene_type": st, "units": dict(UNITS),
           "outline": ol, "period_x": period_x, "openings": ops}
    if missing:
        rec["missing"] = missing
    check(rec)
    return rec


# -------------------------------------------------------------------------------------------- reading
def check(rec) -> dict:
    """``rec`` if it is a geometry record this hemosph reads, else ValueError saying what is wrong."""
    if not isinstance(rec, Mapping):
        raise ValueError(f"a geometry record is a JSON object, got {type(rec).__name__}")
    version = rec.get("geometry_version")
    if not isinstance(version, int) or not 1 <= version <= GEOMETRY_VERSION:
        raise ValueError(f"unsupported geometry_version {version!r} (this hemosph reads 1..{GEOMETRY_VERSION})")
    for key in ("source", "scene_type", "outline", "openings"):
        if key not in rec:
            raise ValueError(f"geometry record without {key!r}")
    ol = rec["outline"]
    if ol is not None and (len(ol) < 3 or any(len(p) != 2 for p in ol)):
        raise ValueError(f"geometry outline must be null or at least 3 points [x, y], got {ol!r}")
    for op in rec["openings"]:
        if op.get("kind") not in _OPENING_KINDS or not isinstance(op.get("index"), int):
            raise ValueError(f"geometry opening needs an int index and a kind in {_OPENING_KINDS}, got {op!r}")
        if op["kind"] == "inlet" and set(LAW_KEYS) - set(op.get("law", {})):
            raise ValueError(f"inlet opening {op['index']} has no complete law (keys {LAW_KEYS}): {op.get('law')!r}")
    return rec


def require(rec: Mapping, what: str, store=None) -> None:
    """Raise :class:`GeometryMissing` when ``what`` (``outline``, ``openings[0].segment``, ...) is listed as
    missing in ``rec``."""
    if what not in rec.get("missing", ()):
        return
    where = f"store {store}" if store is not None else "the store"
    raise GeometryMissing(f"{where} does not record the {what}: it has no {GEOMETRY_FILE} (written before hemosph "
                          f"recorded the geometry) and {rec['missing'][what]}; the readers do not run the geometry "
                          "builder (run the scene again for a store that records it)")


def outline(rec: Mapping, store=None) -> np.ndarray | None:
    """The outline ((M, 2) array [m]); None for a scene that has none; :class:`GeometryMissing` when the
    store does not record it."""
    require(rec, "outline", store)
    return None if rec["outline"] is None else np.asarray(rec["outline"], dtype=np.float64)


def openings(rec: Mapping) -> list[dict]:
    """The opening objects, by index."""
    return sorted((dict(op) for op in rec["openings"]), key=lambda op: op["index"])


def inlets(rec: Mapping) -> list[dict]:
    """The inlet openings, by index."""
    return [op for op in openings(rec) if op["kind"] == "inlet"]


def segment(op: Mapping, rec: Mapping, store=None) -> np.ndarray:
    """The (2, 2) segment of opening ``op`` [m]; :class:`GeometryMissing` when the store does not record it."""
    require(rec, f"openings[{op['index']}].segment", store)
    if op.get("segment") is None:
        raise GeometryMissing(f"opening {op['index']} ({op['kind']}) has no segment in the geometry record")
    return np.asarray(op["segment"], dtype=np.float64)


def width(op: Mapping, rec: Mapping, store=None) -> float:
    """The width of opening ``op`` [m] (:class:`GeometryMissing` when not recorded)."""
    w = op.get("width")
    if w is None or not math.isfinite(float(w)):
        return float(np.hypot(*np.diff(segment(op, rec, store), axis=0)[0]))
    return float(w)
