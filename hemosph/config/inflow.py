"""The inflow law of a velocity inlet: the mean speed U(t) and the prescribed volume (plain data, no numba).

Contract
--------
* A *law* is any object with the attributes :data:`LAW_KEYS` (``waveform``, ``u_peak``, ``period``,
  ``t_table``, ``u_table``, ``ramp``, as on :class:`hemosph.config.scene.Inlet`, whose fields document them).
  The solver passes its scene's ``Inlet``; readers of a store pass :func:`law_from` of the law recorded in
  the store's geometry record (``hemosph.io.geometry``), so an old store is read with its own law.
* :func:`inlet_speed` and :func:`inlet_volume` are the solver's own functions (the inlet buffers move at
  :func:`inlet_speed`); a reader that recomputes the prescribed inflow gets the numbers the run used.
* :func:`law_dict` turns a law into JSON-able plain data (lists, floats, str), :func:`law_from` back into a
  law; keys a mapping does not give take the defaults of :class:`hemosph.config.scene.Inlet`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

__all__ = ["LAW_KEYS", "LAW_UNITS", "InflowLaw", "inlet_speed", "inlet_volume", "law_dict", "law_from"]

#: The attributes of a law, in the order of :class:`hemosph.config.scene.Inlet`.
LAW_KEYS = ("waveform", "u_peak", "period", "t_table", "u_table", "ramp")
#: SI units of the law's numbers ("" for the waveform's name).
LAW_UNITS = {"waveform": "", "u_peak": "m/s", "period": "s", "t_table": "s", "u_table": "m/s", "ramp": "s"}


@dataclasses.dataclass(frozen=True)
class InflowLaw:
    """A law as plain data (see :class:`hemosph.config.scene.Inlet` for the meaning of each key)."""

    waveform: str
    u_peak: float
    period: float
    t_table: tuple
    u_table: tuple
    ramp: float


def inlet_speed(inlet, t: float) -> float:
    """Mean inflow speed U(t), m/s.

    constant:  U = u_peak
    parabolic: U = u_peak (1 - ((t' - T/2) / (T/2))^2), t' = t mod T (the simplified LV's pulse)
    table:     U = periodic linear interpolation of (t_table, u_table), t' = t mod T
    times the start-up ramp (1 - cos(pi t / ramp)) / 2 for t < ramp.
    """
    T = inlet.period
    tp = t % T if T > 0 else t
    if inlet.waveform == "constant":
        U = inlet.u_peak
    elif inlet.waveform == "parabolic":
        half = 0.5 * T
        U = inlet.u_peak * max(0.0, 1.0 - ((tp - half) / half) ** 2)
    else:
        ts = np.asarray(inlet.t_table, float)
        us = np.asarray(inlet.u_table, float)
        U = float(np.interp(tp, ts, us, period=T))
    if inlet.ramp > 0 and t < inlet.ramp:
        U *= 0.5 * (1.0 - math.cos(math.pi * t / inlet.ramp))
    return U


def inlet_volume(inlet, width: float, t0: float, t1: float, n: int = 20001) -> float:
    """Prescribed inflow volume per unit depth, int_{t0}^{t1} U(t) W dt (trapezoid on n points), m^2."""
    ts = np.linspace(t0, t1, n)
    us = np.array([inlet_speed(inlet, t) for t in ts])
    return float(np.trapezoid(us, ts) * width)


def law_dict(inlet) -> dict:
    """The law of ``inlet`` (an ``Inlet`` or any law) as JSON-able plain data, keys :data:`LAW_KEYS`."""
    out = {}
    for k in LAW_KEYS:
        v = getattr(inlet, k)
        out[k] = [float(x) for x in v] if isinstance(v, tuple | list | np.ndarray) else (
            str(v) if k == "waveform" else float(v))
    return out


def _defaults() -> dict:
    from hemosph.config.scene import Inlet

    default = Inlet()
    return {k: getattr(default, k) for k in LAW_KEYS}


def law_from(mapping: Mapping) -> InflowLaw:
    """An :class:`InflowLaw` from a mapping (a recorded law, a scene's ``[inlet]`` table); missing keys take
    the defaults of :class:`hemosph.config.scene.Inlet`, other keys are ignored."""
    d = _defaults()
    d.update({k: mapping[k] for k in LAW_KEYS if k in mapping})
    return InflowLaw(waveform=str(d["waveform"]), u_peak=float(d["u_peak"]), period=float(d["period"]),
                     t_table=tuple(float(x) for x in d["t_table"]), u_table=tuple(float(x) for x in d["u_table"]),
                     ramp=float(d["ramp"]))
