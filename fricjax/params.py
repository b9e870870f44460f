"""The params JSON (``"format": "fricjax.params/1"``) as the core's objects: written by
``fricjax identify`` and read by ``fricjax synthesize / tune / sweep`` and by the certificate
checks (a controller or tuned file's ``"plant"`` block is a params dict with its drive). Its
schema is the ``params`` kind of :mod:`fricjax.formats`; its fields are documented in
``docs/identify.md``. Core, so that a check of a file needs no identification code; the names
are also :mod:`fricjax.identify`'s.
"""

from __future__ import annotations

import jax.numpy as jnp

from fricjax import formats
from fricjax.controllers.load_ff import params_load
from fricjax.drivespec import apply_drive, drive_from_json
from fricjax.friction import LuGreParams, StribeckParams
from fricjax.fuzzy import FuzzyParams, Gaussian, Triangular
from fricjax.plant import Joint

FORMAT = formats.tag("params")


def load_params(path, what: str = "params") -> dict:
    """Read a params JSON file (or check a parsed dict) through the params schema
    (:func:`fricjax.formats.read`: the tag, the required fields and their types); returns the
    dict. ``what`` names it in the one-line errors (e.g. ``"PARAMS"``)."""
    return formats.read("params", path, what=what)


def params_to_stribeck(params: dict):
    """:class:`fricjax.friction.StribeckParams` of the static map."""

    s = params["stribeck"]
    return StribeckParams(*(float(s[k]) for k in StribeckParams._fields))


def params_to_lugre(params: dict, sigma1: float = 0.0):
    """:class:`fricjax.friction.LuGreParams`: the static map with the fitted ``sigma0``
    (``sigma1`` is not identified; 0 by default). Its steady state is the static map."""

    return LuGreParams(params_to_stribeck(params), float(params["sigma0"]), float(sigma1))


def params_to_fuzzy(params: dict):
    """:class:`fricjax.fuzzy.FuzzyParams` of the fitted eq. 9 model."""

    f = params["fuzzy"]
    m = f.get("membership", "triangular")
    memb = Gaussian(float(f.get("width", 0.5))) if m == "gaussian" else Triangular()
    return FuzzyParams(
        jnp.asarray(f["nodes"], float),
        jnp.asarray(f["alpha"], float),
        float(f["sigma0"]),
        float(f["d0"]),
        memb,
    )


def params_to_joint(params: dict, *, model: str = "lugre", **overrides):
    """A rigid :class:`fricjax.plant.Joint` with the identified inertia, bias, friction and
    position-dependent load (:func:`params_to_load`).

    ``model``: ``"lugre"`` (static map + ``sigma0``), ``"stribeck"`` (static map) or ``"fuzzy"``
    (the eq. 9 model). ``overrides`` replace any other field of ``Joint`` (limits, sensor...).
    """

    fr = {"lugre": params_to_lugre, "stribeck": params_to_stribeck, "fuzzy": params_to_fuzzy}[
        model
    ](params)
    return Joint(
        inertia=float(params["inertia"]),
        friction=fr,
        bias=float(params["bias"]),
        load=params_to_load(params),
    )._replace(**overrides)


def params_to_load(params: dict):
    """:class:`fricjax.plant.PositionLoad` of the params ``"load"`` block, None where there is
    none (``order`` 0, or a file written before the block existed)."""

    return params_load(params)


def joint_from_params(params: dict, spec):
    """The rigid (LuGre) joint of a params dict with the drive ``spec``
    (:class:`fricjax.drivespec.DriveSpec`)."""

    return apply_drive(params_to_joint(params), spec)


def plant_joint(plant: dict):
    """The joint of a controller or tuned file's ``"plant"`` block: the params it holds with
    the drive it was designed on (``plant["drive"]``)."""

    return joint_from_params(plant, drive_from_json(plant["drive"], "plant.drive"))
