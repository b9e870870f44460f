"""Tuned coordinates: which gain fields a tuner moves, and the map between a flat coordinate
vector ``x`` ``(P,)`` and a gains NamedTuple (``"linear"`` fields are the gain itself, ``"log"``
fields ``start * exp(x)``, so positive gains stay positive, ``"abs"`` fields ``|x|``: a gain that
must be >= 0 (its kind's ``nonneg``, :mod:`fricjax.controllers.registry`) starting at 0, where
no log-scale exists, stays >= 0). Shared by the objective, the search and the tuner
(:mod:`fricjax.tune.tuner`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from fricjax.controllers import registry
from fricjax.errors import SpecError, message

#: The coordinate transforms (:class:`Param`).
TRANSFORMS = ("linear", "log", "abs")


class Param(NamedTuple):
    """One tuned gain field: ``transform`` is ``"linear"`` (``field = x``), ``"log"``
    (``field = start * exp(x)``, elementwise) or ``"abs"`` (``field = |x|``, elementwise; its
    derivative at ``x = 0`` taken as 1, so a gradient search can leave 0)."""

    field: str
    transform: str


def default_params(start) -> tuple[Param, ...]:
    """The fields tuned by default on ``start``: its kind's ``tuned(start)``
    (:mod:`fricjax.controllers.registry`; e.g. fuzzy_ff adds ``theta`` and ``gamma`` when the
    start adapts, ``gamma > 0``)."""
    k = registry.kind_of(start, "tuned")
    return tuple(Param(*p) for p in k.tuned(start))


class _ByType(Mapping):
    """gains type -> the fields its kind tunes by default, read live from the registry (for a
    kind whose default depends on the start, the start's preset is asked: use
    :func:`default_params` with the start itself)."""

    def _kind(self, t):
        k = next((k for k in registry.kinds() if k.gains is t and k.tuned), None)
        if k is None:
            raise KeyError(t)
        return k

    def __getitem__(self, t):
        k = self._kind(t)
        sample = _defaults_instance(t)
        return tuple(Param(*p) for p in k.tuned(sample))

    def __iter__(self):
        return iter(k.gains for k in registry.kinds() if k.tuned)

    def __len__(self):
        return len(tuple(iter(self)))


def _defaults_instance(t):
    """An instance of gains type ``t`` with its field defaults (0 where none: what a kind's
    ``tuned`` reads of a start is which optional parts are switched on)."""
    d = getattr(t, "_field_defaults", {})
    return t(**{f: d.get(f, 0.0) for f in t._fields})


#: Fields tuned by default, per gains type (:func:`default_params` on a start says it for that
#: start).
DEFAULT_PARAMS: Mapping = _ByType()


class Layout(NamedTuple):
    """Where each coordinate of ``x`` goes: ``names`` (e.g. ``"l[3]"``), and per parameter
    field the slice of ``x`` and the entry indices it fills."""

    names: tuple[str, ...]
    params: tuple[Param, ...]
    slots: tuple[tuple[int, int, tuple[int, ...] | None], ...]  # (lo, hi, entries or None)


def layout(start, params: Sequence[Param]) -> Layout:
    """The coordinates of ``params`` on ``start`` (validated; raises :class:`SpecError`)."""
    names, slots, lo = [], [], 0
    seen = set()
    params = [_as_param(start, p) for p in params]
    for p in params:
        if p.field not in start._fields or p.field in ("fuzzy",):
            raise SpecError(
                message(
                    "params",
                    f"a float field of {type(start).__name__} {start._fields}",
                    p.field,
                    "name a gain field, e.g. Param('l', 'linear')",
                )
            )
        if p.transform not in TRANSFORMS:
            raise SpecError(
                message(f"params.{p.field}", f"one of {TRANSFORMS}", p.transform, "pick one")
            )
        if p.field in seen:
            raise SpecError(message("params", "each field once", p.field, "remove the repeat"))
        seen.add(p.field)
        val = np.asarray(getattr(start, p.field), float)
        if val.ndim == 0:
            if p.transform == "log" and not val > 0:
                raise SpecError(
                    message(
                        f"params.{p.field}",
                        "a positive start for a 'log' field",
                        float(val),
                        "use 'linear' or start from a positive gain",
                    )
                )
            names.append(p.field)
            slots.append((lo, lo + 1, None))
            lo += 1
        else:
            if p.transform == "log" and np.any(val < 0):
                raise SpecError(
                    message(
                        f"params.{p.field}",
                        "entries >= 0 for a 'log' field",
                        val.tolist(),
                        "use 'linear' for signed gains",
                    )
                )
            idx = (
                tuple(int(i) for i in np.flatnonzero(val != 0))
                if p.transform == "log"
                else (tuple(range(val.size)))
            )
            names += [f"{p.field}[{i}]" for i in idx]
            slots.append((lo, lo + len(idx), idx))
            lo += len(idx)
        # Params are kept in the normalized form.
    params = tuple(params)
    if lo == 0:
        raise SpecError(
            message(
                "params", "at least one tunable entry", "none", "tune e.g. Param('l', 'linear')"
            )
        )
    return Layout(tuple(names), params, tuple(slots))


def pack(start, lay: Layout) -> np.ndarray:
    """``x`` of ``start`` itself (``log`` coordinates 0, ``linear`` the gains), ``(P,)``."""
    x = np.zeros(len(lay.names))
    for p, (lo, hi, idx) in zip(lay.params, lay.slots):
        if p.transform != "log":
            val = np.asarray(getattr(start, p.field), float)
            x[lo:hi] = val if idx is None else val.reshape(-1)[list(idx)]
    return x


def coordinates_of(gains, start, lay: Layout) -> np.ndarray:
    """The inverse of :func:`unpack`: ``x`` ``(P,)`` with ``unpack(start, lay, x) == gains``
    (``log`` coordinates ``log(gains / start)``)."""
    x = np.zeros(len(lay.names))
    for p, (lo, hi, idx) in zip(lay.params, lay.slots):
        sel = slice(None) if idx is None else list(idx)
        val = np.asarray(getattr(gains, p.field), float).reshape(-1)[sel]
        if p.transform == "log":
            val = np.log(val / np.asarray(getattr(start, p.field), float).reshape(-1)[sel])
        x[lo:hi] = val
    return x


def unpack(start, lay: Layout, x):
    """The gains of coordinates ``x`` ``(P,)`` (traceable)."""
    upd = {}
    for p, (lo, hi, idx) in zip(lay.params, lay.slots):
        base = jnp.asarray(getattr(start, p.field), float)
        xs = x[lo:hi]
        if p.transform == "abs":
            xs = jnp.where(xs >= 0, xs, -xs)  # |x| with derivative 1 at 0
        if idx is None:
            upd[p.field] = xs[0] if p.transform != "log" else base * jnp.exp(xs[0])
        else:
            new = xs if p.transform != "log" else base[jnp.asarray(idx)] * jnp.exp(xs)
            upd[p.field] = base.at[jnp.asarray(idx)].set(new)
    return start._replace(**upd)


def concrete_gains(start, lay: Layout, x):
    """:func:`unpack` with concrete floats (for JSON, the LMI and the controller).

    ``x``: the tuned coordinates, shape ``(layout.size,)``; returns the gains NamedTuple.
    """
    g = unpack(start, lay, jnp.asarray(x, float))
    out = {}
    for p in lay.params:
        v = np.asarray(getattr(g, p.field), float)
        out[p.field] = float(v) if v.ndim == 0 else jnp.asarray(v)
    return start._replace(**out)


def _as_param(start, p) -> Param:
    """A :class:`Param` from a Param, a ``(field, transform)`` pair or a field name (``"log"``
    if every entry of the start's field is >= 0 with one > 0; ``"abs"`` if every entry is 0 and
    the kind declares the field ``nonneg``; else ``"linear"``)."""
    if isinstance(p, Param):
        return p
    if isinstance(p, str):
        if p not in start._fields:
            raise SpecError(
                message(
                    "params",
                    f"a field of {type(start).__name__} {start._fields}",
                    p,
                    "name a gain field",
                )
            )
        try:
            v = np.asarray(getattr(start, p), float)
        except (TypeError, ValueError):
            raise SpecError(
                message("params", "a float field", p, "name a gain field, e.g. 'kp'")
            ) from None
        if np.all(v >= 0) and np.any(v > 0):
            return Param(p, "log")
        return Param(p, "abs" if np.all(v == 0) and p in _nonneg(start) else "linear")
    return Param(*p)


def _nonneg(start) -> tuple:
    """The fields of ``start``'s kind that must be >= 0 (its registry ``nonneg``; none for gains
    of no registered kind)."""
    k = next((k for k in registry.kinds() if type(start) is k.gains), None)
    return () if k is None else tuple(k.nonneg)
