"""The uncertainty box: how far the joint may be from its model, built once and used everywhere.

One :class:`Box` per joint, built by :func:`uncertainty_box` from the params file (what identify
measured where it did, else a stated relative width), is what every consumer reads:

* the sampled certificates (frozen-vertex and common-P, :mod:`fricjax.design`): the relative
  half-width of every parameter of the sampled model (:func:`sampled_box`; an asymmetric
  interval as its two ends, ``[down, up]``);
* the paper's continuous LMI (``synthesize --model continuous``, ``tune --certificate
  continuous``): the absolute half-widths ``(dsigma0, dd0)`` of the fuzzy model's ``sigma0``
  [N m/rad] and ``d0`` [N m s/rad] (:func:`continuous_box`);
* the sweep and the tuner's training plants: a uniform draw over each interval
  (:func:`fricjax.sweep.identified_spec`, the built-in joint's ``default_spec``).

Entries are relative deviations: ``name -> (down, up)``, the value within ``nominal * [1 - down,
1 + up]`` (kept as deviations so that a stated ``+-0.2`` stays exactly 0.2). The identified
ones: ``sigma0`` from identify's profile-likelihood interval (``uncertainty.sigma0_interval``)
where the reversals determine it (``sigma0_identifiable``), and ``d0`` from its Gauss-Newton
half-width (``uncertainty.dd0``); every other parameter (and those two where identify could not
bound them) at the stated ``+-width``. A parameter the joint lacks (no transmission: no
stiffness) has no vertex: the sampled model drops it. The position-dependent load's magnitude
(``"load"``: every Fourier coefficient of params.json's ``"load"`` scaled by one factor, ``m g l``
of a gravity load) is in the box only where the params have a load, at the stated ``+-width``
(identify's held-out fit bounds the load's shape, not its error over other joints).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from fricjax.design.sampled_model import BOX_PARAMETERS, LOAD, box_entry
from fricjax.errors import ParameterError, message

#: The stated relative half-width of a parameter nothing measured (+-20 %).
DEFAULT_WIDTH = 0.2

#: The box's parameters: the sampled model's (sweep names) and the fuzzy model's ``d0``; the
#: load's magnitude :data:`fricjax.design.sampled_model.LOAD` joins them where there is a load.
PARAMETERS = (*BOX_PARAMETERS, "d0")


def has_params_load(params: dict | None) -> bool:
    """Whether an identify PARAMS dict has a position-dependent load (``load.order`` > 0)."""
    ld = (params or {}).get("load") or {}
    return bool(ld.get("order"))


class Box(NamedTuple):
    """``intervals``: name -> ``(down, up)`` relative deviations [-]; ``source``: name ->
    ``"identified"`` or ``"stated +-W %"`` (what the box is made of)."""

    intervals: dict
    source: dict

    def half_width(self, name: str) -> float:
        """The symmetric relative half-width that covers ``name``'s interval [-]."""
        return max(self.intervals[name])


def _check_width(width) -> float:
    w = float(width)
    if not (math.isfinite(w) and 0.0 <= w < 1.0):
        raise ParameterError(
            message("box width", "a relative half-width in [0, 1)", width, "e.g. 0.2 for +-20 %")
        )
    return w


def uncertainty_box(params: dict | None = None, *, width: float = DEFAULT_WIDTH) -> Box:
    """The box of a joint: ``params`` an identify PARAMS dict (None: the built-in joint, every
    parameter stated), ``width`` the stated relative half-width [-] of every parameter the
    params file does not bound (module docstring)."""
    w = _check_width(width)
    stated = f"stated +-{100 * w:g} %"
    names = (*PARAMETERS, LOAD) if has_params_load(params) else PARAMETERS
    iv = dict.fromkeys(names, (w, w))
    src = dict.fromkeys(names, stated)
    unc = (params or {}).get("uncertainty") or {}
    fz = (params or {}).get("fuzzy") or {}
    for name, nominal, half in (
        ("sigma0", fz.get("sigma0"), "dsigma0"),
        ("d0", fz.get("d0"), "dd0"),
    ):
        got = _identified(name, unc, nominal, half)
        if got is not None:
            iv[name], src[name] = got, "identified"
    return Box(iv, src)


def _identified(name, unc: dict, nominal, half: str):
    """``(down, up)`` relative deviations of ``name`` from the params file's ``uncertainty``
    block, or None where identify could not bound it (``sigma0_identifiable`` false, a
    half-width as large as the estimate, or no entry)."""
    if not nominal or unc.get(f"{name}_identifiable") is False:
        return None
    lohi = unc.get(f"{name}_interval")
    if isinstance(lohi, (list, tuple)) and len(lohi) == 2:
        lo, hi = float(lohi[0]) / float(nominal), float(lohi[1]) / float(nominal)
        if math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= 1.0 <= hi:
            return 1.0 - lo, hi - 1.0
    if unc.get(half) is None:
        return None
    h = float(unc[half])
    if not (math.isfinite(h) and h >= 0):
        raise ParameterError(
            message(f"PARAMS.uncertainty.{half}", "a half-width >= 0", unc[half], "fix the file")
        )
    r = h / float(nominal)
    return (r, r) if r < 1.0 else None


def sampled_box(box: Box, names=BOX_PARAMETERS) -> dict:
    """``{name: relative half-width, or [down, up] for an interval that is not symmetric}`` of
    the sampled model's parameters (the form :func:`fricjax.design.sampled_vertices.build_vertices`
    takes: its corners are the interval's ends), the load's where the box has one; zero widths
    dropped (``{}``: the nominal model alone)."""
    names = (*names, LOAD) if LOAD in box.intervals and LOAD not in names else names
    return {n: box_entry(*box.intervals[n]) for n in names if box.half_width(n) > 0}


def joint_box(params: dict | None, width: float = DEFAULT_WIDTH) -> dict:
    """The sampled box (:func:`sampled_box`) of a joint's params at the stated ``width``, what
    ``--box-width width`` asks for; ``width = 0``: ``{}``, the nominal models alone."""
    return sampled_box(uncertainty_box(params, width=width)) if width > 0 else {}


def continuous_box(box: Box, fuzzy) -> tuple[float, float]:
    """``(dsigma0, dd0)``: the continuous LMI's absolute half-widths of ``fuzzy``'s ``sigma0``
    [N m/rad] and ``d0`` [N m s/rad] (the larger side of each interval)."""
    return (
        box.half_width("sigma0") * float(fuzzy.sigma0),
        box.half_width("d0") * float(fuzzy.d0),
    )
