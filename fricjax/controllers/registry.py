"""The one registry of controller kinds: each kind is one :class:`Kind`, declared once
(:mod:`fricjax.controllers.kinds` for the built-in ones) and read by every consumer.

A kind bundles everything fricjax needs to run, store, tune, certify and deploy one controller:

* ``name`` (the ``"kind"`` of its JSON gains block, a ``--kind`` choice), ``gains`` (its
  NamedTuple type), ``units`` (field -> SI unit of the rotary joint), ``doc`` (one line);
* ``controller(order=2, reading="consistent") -> Controller`` (:mod:`fricjax.simulate`'s
  ``(init, step)`` pair; ``order`` the Q-filter order of an observer, ``reading`` the proposed
  controller's signs; a kind ignores what it does not use);
* ``to_dict(gains, order=None) -> dict`` and ``from_dict(d, dt) -> gains`` (validated), the
  JSON form, and ``schema`` the gains-block rule of :data:`fricjax.formats.GAINS` (pure data,
  see below);
* ``validate(gains, dt)``: one-line :mod:`fricjax.errors` for gains the controller cannot run;
* ``preset(nominal) -> gains``: the kind's Table II start on a joint described by a
  :class:`Nominal` (its inertia, viscous term, fuzzy model, delay): how the kind scales to a
  joint, used by ``fricjax synthesize``/``tune`` on the built-in joint and by
  :func:`fricjax.runner.presets_from_params`;
* ``tuned(start) -> ((field, transform), ...)``: the fields a tuner moves by default
  (:mod:`fricjax.tune.coordinates`: ``"log"`` keeps a positive gain positive), and
  ``tunable``: every field ``tune --fields`` accepts, ``nonneg``: the fields that must be >= 0
  (a tuner keeps them so: ``"log"`` from a positive start, ``"abs"`` from 0);
* ``feedback``: the two fields the sampled model's output feedback ``K = -(f_0, f_1)`` sets
  (a built-in kind's is its schema's ``"feedback"``, pure data)
  (``u = K y``, ``y = (e, v)``), ``lti(gains, node, dt, order=2) -> ControllerLTI``: the
  controller at a frozen node (:mod:`fricjax.design.sampled_model`), ``outer = (field,
  candidates)``: the field the synthesis' outer loop moves (one ``K`` does not hold) and
  ``candidates(gains) -> [gains]``; None where the kind has no sampled model (then no
  certificate, no synthesis) or no outer loop;
* ``c_step(gains, order=2, reading="consistent") -> CKind``: the step as C99
  (:mod:`fricjax.export_c`); None where the kind has no C export;
* ``load``: the gains field that holds the kind's load feed-forward (a
  :class:`fricjax.plant.PositionLoad`, :mod:`fricjax.controllers.load_ff`: the identified
  position-dependent load added to the command), which presets on an identified joint set
  and whose linearization its ``lti`` takes as ``load_gain``; None where the kind has none.

:func:`register` adds a kind (and its schema, with its ``"feedback"``, to
:data:`fricjax.formats.GAINS` when that table does not know it yet); :func:`get`, :func:`names`,
:func:`kind_of` and :func:`kinds` read it.

Why :data:`fricjax.formats.GAINS` stays a table of its own: :mod:`fricjax.formats` is numpy and
stdlib only (:mod:`fricjax.plainjson` loads it by path without JAX), while a kind holds JAX
controllers. So the built-in schemas are pure data there, each kind's ``schema`` *is* that
entry (not a copy), and ``tests/test_registry.py`` checks that every kind's JSON form and its
schema name the same fields.

This module imports nothing of fricjax but :mod:`fricjax.formats` and :mod:`fricjax.errors`, so
every controller module may import it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from fricjax import formats
from fricjax.errors import FricjaxTypeError, ParameterError, message

__all__ = [
    "Kind",
    "Nominal",
    "ControllerLTI",
    "CKind",
    "make_lti",
    "c_double",
    "register",
    "unregister",
    "get",
    "names",
    "Names",
    "kinds",
    "kind_of",
    "to_K",
    "from_K",
]


class Kind(NamedTuple):
    """One controller kind (module docstring for each field)."""

    name: str
    gains: type
    units: dict
    doc: str
    controller: Callable[..., Any]
    to_dict: Callable[..., dict]
    from_dict: Callable[..., Any]
    validate: Callable[..., None]
    schema: dict
    preset: Callable[[Any], Any] | None = None
    tuned: Callable[[Any], tuple] | None = None
    tunable: tuple = ()
    feedback: tuple | None = None
    lti: Callable[..., Any] | None = None
    outer: tuple | None = None  # (field, candidates(gains) -> [gains])
    c_step: Callable[..., Any] | None = None
    load: str | None = None  # the gains field of the load feed-forward
    nonneg: tuple = ()


class Nominal(NamedTuple):
    """What a preset needs of a joint: ``inertia`` the total inertia [kg m^2], ``fv`` the viscous
    coefficient [N m s/rad], ``fuzzy`` its fuzzy model (:class:`fricjax.fuzzy.FuzzyParams`, None
    where it has none), ``delay`` [samples, 0 or 1], ``dt`` [s] the control period, ``joint`` the
    :class:`fricjax.plant.Joint` when there is one (None for a params file), ``load`` the
    identified position-dependent load (:class:`fricjax.plant.PositionLoad`, None for none)
    that a kind with a load field feeds forward."""

    inertia: float
    fv: float
    fuzzy: Any
    delay: float
    dt: float = 1e-3
    joint: Any = None
    load: Any = None


class ControllerLTI(NamedTuple):
    """A controller at a frozen node, discrete at ``dt``: ``x_c+ = Ac x_c + Bcy y + Bcu u``,
    ``tau_cmd = Cc x_c + Dcy y + Dcu u``; ``y = (e, v)`` (2,), ``u`` (1,) = ``K y``.
    Shapes ``Ac (nc, nc)``, ``Bcy (nc, 2)``, ``Bcu (nc, 1)``, ``Cc (1, nc)``, ``Dcy (1, 2)``,
    ``Dcu (1, 1)``; ``names`` the ``nc`` state names."""

    Ac: np.ndarray
    Bcy: np.ndarray
    Bcu: np.ndarray
    Cc: np.ndarray
    Dcy: np.ndarray
    Dcu: np.ndarray
    names: tuple


def make_lti(Ac, Bcy, Bcu, Cc, Dcy, Dcu, names) -> ControllerLTI:
    """A :class:`ControllerLTI` from nested lists or arrays, reshaped to its shapes."""
    nc = len(names)
    return ControllerLTI(
        np.asarray(Ac, float).reshape(nc, nc),
        np.asarray(Bcy, float).reshape(nc, 2),
        np.asarray(Bcu, float).reshape(nc, 1),
        np.asarray(Cc, float).reshape(1, nc),
        np.asarray(Dcy, float).reshape(1, 2),
        np.asarray(Dcu, float).reshape(1, 1),
        tuple(names),
    )


class CKind(NamedTuple):
    """The C of one controller kind (:mod:`fricjax.export_c`).

    ``state``: member declarations of ``fricjax_controller_state`` (e.g. ``"double y[2];"``);
    ``constants``: ``(name, value or sequence of values)`` pairs, emitted as ``static const
    double`` (an int as ``#define``); ``init``: body of ``init(s, o)``; ``step``: body of
    ``step(s, o)`` that ends in ``return <effort>;``; ``helpers``: extra static C functions;
    ``kind``: its name as the header states it.
    """

    kind: str
    state: tuple
    constants: tuple
    init: str
    step: str
    helpers: str = ""


def c_double(x: float) -> str:
    """An exact C99 literal of the scalar ``x`` (hexadecimal, in whatever unit ``x`` has),
    ``HUGE_VAL`` for infinities."""
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    return f"{x.hex()} /* {x!r} */" if x != 0 else ("-0.0" if math.copysign(1, x) < 0 else "0.0")


#: name -> Kind, in registration order (the built-in kinds first).
_KINDS: dict[str, Kind] = {}
#: names whose schema :func:`register` added to formats.GAINS (removed again by unregister)
_ADDED_SCHEMAS: set = set()


def register(kind: Kind, *, replace: bool = False) -> Kind:
    """Add ``kind`` to the registry (``replace`` an existing one of the same name); its
    ``schema`` goes into :data:`fricjax.formats.GAINS` if that table has no entry of the name.
    Returns ``kind``."""

    if not isinstance(kind, Kind):
        raise FricjaxTypeError(message("kind", "a registry.Kind", type(kind).__name__, "build one"))
    if not (isinstance(kind.name, str) and kind.name.isidentifier()):
        raise ParameterError(message("kind.name", "an identifier", kind.name, "e.g. 'my_pd'"))
    if not (isinstance(kind.gains, type) and hasattr(kind.gains, "_fields")):
        raise FricjaxTypeError(
            message("kind.gains", "a NamedTuple type", kind.gains, "pass the gains class")
        )
    if not replace and kind.name in _KINDS:
        raise ParameterError(
            message("kind.name", "a name not registered yet", kind.name, "pass replace=True")
        )
    for other in _KINDS.values():
        if other.gains is kind.gains and other.name != kind.name:
            raise ParameterError(
                message(
                    "kind.gains",
                    "a gains type of one kind only",
                    f"{kind.gains.__name__} (of {other.name!r})",
                    "give the new kind its own gains NamedTuple",
                )
            )
    if kind.feedback is not None and not set(kind.feedback) <= set(kind.gains._fields):
        raise ParameterError(
            message(
                "kind.feedback",
                f"two fields of {kind.gains._fields}",
                kind.feedback,
                "name the gains K sets",
            )
        )
    if kind.load is not None and kind.load not in kind.gains._fields:
        raise ParameterError(
            message(
                "kind.load",
                f"a field of {kind.gains._fields}",
                kind.load,
                "name the gains field that holds the load feed-forward",
            )
        )
    if kind.name not in formats.GAINS:
        fb = {} if kind.feedback is None else {"feedback": tuple(kind.feedback)}
        formats.GAINS[kind.name] = {**kind.schema, **fb}
        _ADDED_SCHEMAS.add(kind.name)
    _KINDS[kind.name] = kind
    return kind


def unregister(name: str) -> None:
    """Remove a kind added by :func:`register` (and the schema it added)."""

    _KINDS.pop(name, None)
    if name in _ADDED_SCHEMAS:
        formats.GAINS.pop(name, None)
        _ADDED_SCHEMAS.discard(name)


def kinds() -> tuple[Kind, ...]:
    """Every registered kind, in registration order."""
    return tuple(_KINDS.values())


def names(*need: str) -> tuple[str, ...]:
    """The registered names, in order; with ``need`` (field names of :class:`Kind`, e.g.
    ``"lti"``, ``"c_step"``, ``"preset"``) only the kinds that have all of them."""
    return tuple(k.name for k in _KINDS.values() if all(getattr(k, f) for f in need))


class Names(Sequence):
    """The registered names with ``need`` (as :func:`names`), read live: a CLI's ``choices``
    (argparse iterates and tests ``in``), so a kind registered later is offered too."""

    def __init__(self, *need: str):
        self.need = need

    def __getitem__(self, i):
        return names(*self.need)[i]

    def __len__(self):
        return len(names(*self.need))

    def __contains__(self, name):
        return name in names(*self.need)

    def __repr__(self):
        return repr(names(*self.need))


def get(name: str, *need: str, what: str = "kind") -> Kind:
    """The kind ``name`` (a one-line :class:`fricjax.errors.ParameterError` naming ``what`` and
    the registered names otherwise); ``need``: fields it must have (as :func:`names`)."""
    k = _KINDS.get(name) if isinstance(name, str) else None
    if k is None or not all(getattr(k, f) for f in need):
        ok = names(*need)
        extra = f" with {', '.join(need)}" if need else ""
        raise ParameterError(
            message(what, f"a controller kind{extra}: one of {list(ok)}", name, "pick one")
        )
    return k


def kind_of(gains, *need: str) -> Kind:
    """The kind whose gains type ``gains`` is (a one-line :class:`fricjax.errors.FricjaxTypeError`
    naming the registered types otherwise)."""
    k = next((k for k in _KINDS.values() if type(gains) is k.gains), None)
    if k is None:
        k = next((k for k in _KINDS.values() if isinstance(gains, k.gains)), None)
    if k is None:
        raise FricjaxTypeError(
            message(
                "gains",
                " or ".join(k.gains.__name__ for k in _KINDS.values()),
                type(gains).__name__,
                "build gains with fricjax.controllers",
            )
        )
    if not all(getattr(k, f) for f in need):
        raise FricjaxTypeError(
            message(
                "gains",
                f"gains of a kind with {', '.join(need)}: {list(names(*need))}",
                f"{type(gains).__name__} ({k.name})",
                "pick a kind that has them",
            )
        )
    return k


def to_K(kind: Kind, gains) -> np.ndarray:
    """The sampled model's output feedback ``K = -(f_0, f_1)`` ``(1, 2)`` of ``gains``."""
    a, b = kind.feedback
    return np.array([[-float(getattr(gains, a)), -float(getattr(gains, b))]])


def from_K(kind: Kind, gains, K):
    """``gains`` with the two :attr:`Kind.feedback` fields set from ``K`` ``(1, 2)``."""
    a, b = kind.feedback
    K = np.asarray(K, float).ravel()
    return gains._replace(**{a: float(-K[0]), b: float(-K[1])})
