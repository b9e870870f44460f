"""The training plants of a tuning, drawn once for every method and the fair comparison: the
nominal joint and ``n - 1`` draws of a sweep spec (:class:`fricjax.sweep.Spec`: the built-in
``default_spec(width)`` or an identified joint's), each a :func:`fricjax.sweep.sampling.perturb`
of the joint, with its own torque-noise key.

Sample ``i`` of seed ``s`` is the sweep's sample ``i`` of seed ``s`` (counter-based streams), so
training draws at one seed are disjoint from a held-out sweep at another.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import numpy as np

from fricjax.errors import ParameterError, message
from fricjax.sweep.sampling import _check_seed, _draw_all, perturb, validate_spec
from fricjax.sweep.specs import default_spec


class Plants(NamedTuple):
    """``n`` plants of one joint: ``values (n, P)`` of the spec's parameters ``names`` (row 0
    the nominal values), ``keys (n, 2)`` their torque-noise keys (row 0 ``PRNGKey(noise_key)``,
    the others the sweep's per-sample keys)."""

    values: np.ndarray
    keys: np.ndarray
    names: tuple
    spec: Any  # the checked spec (fricjax.sweep.sampling.ValidSpec)


def draw_plants(
    joint, n: int, *, spec=None, width: float = 0.2, seed: int = 0, noise_key: int = 0
) -> Plants:
    """The nominal ``joint`` and samples ``0 .. n - 2`` of ``spec`` (default
    :func:`fricjax.sweep.default_spec` ``(width)``: every plant parameter uniform within
    ``+-width``) at sweep ``seed`` (module docstring)."""

    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise ParameterError(message("plants", "an integer >= 1", n, "e.g. --plants 4"))
    vspec = validate_spec(default_spec(width) if spec is None else spec, joint)
    nom = np.asarray(vspec.nominals, float)[None, :]
    keys0 = np.asarray(jax.random.PRNGKey(noise_key))[None, :]
    if n > 1:
        vals, keys = _draw_all(vspec, _check_seed(seed), 0, n - 1)
        values = np.concatenate([nom, vals])
        keys = np.concatenate([keys0, keys.astype(keys0.dtype)])
    else:
        values, keys = nom, keys0
    return Plants(values, keys, vspec.names, vspec)


def plant_joints(joint, n: int, *, spec=None, width: float = 0.2, seed: int = 0) -> list:
    """:func:`draw_plants` as joints: ``[joint]`` and the ``n - 1`` drawn ones, each
    ``perturb(joint, row)`` (``n = 1``: ``[joint]``, no spec needed)."""

    if n == 1:
        return [joint]
    p = draw_plants(joint, n, spec=spec, width=width, seed=seed)
    return [joint] + [perturb(joint, dict(zip(p.names, map(float, row)))) for row in p.values[1:]]
