"""The params JSON (``"format": "fricjax.params/1"``), written by ``fricjax identify`` and read by
``fricjax synthesize / tune / sweep``. Its fields are documented in ``docs/identify.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

from fricjax.errors import DataError

FORMAT = "fricjax.params/1"


def load_params(path) -> dict:
    """Read a params JSON file and check its format tag; returns the dict."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(
            f"{path}: no such file; pass the JSON written by fricjax identify --out"
        ) from None
    except json.JSONDecodeError as e:
        raise DataError(
            f"{path}: not valid JSON (line {e.lineno}: {e.msg}); pass the file "
            "written by fricjax identify --out"
        ) from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        got = d.get("format") if isinstance(d, dict) else type(d).__name__
        raise DataError(
            f"{path}: format {got!r} is not {FORMAT!r}; pass a params file written "
            "by fricjax identify"
        )
    for key in ("inertia", "bias", "stribeck", "sigma0", "fuzzy"):
        if key not in d:
            raise DataError(f"{path}: missing field {key!r}; re-run fricjax identify")
    return d


def params_to_stribeck(params: dict):
    """:class:`fricjax.friction.StribeckParams` of the static map."""
    from fricjax.friction import StribeckParams

    s = params["stribeck"]
    return StribeckParams(*(float(s[k]) for k in StribeckParams._fields))


def params_to_lugre(params: dict, sigma1: float = 0.0):
    """:class:`fricjax.friction.LuGreParams`: the static map with the fitted ``sigma0``
    (``sigma1`` is not identified; 0 by default). Its steady state is the static map."""
    from fricjax.friction import LuGreParams

    return LuGreParams(params_to_stribeck(params), float(params["sigma0"]), float(sigma1))


def params_to_fuzzy(params: dict):
    """:class:`fricjax.fuzzy.FuzzyParams` of the fitted eq. 9 model."""
    import jax.numpy as jnp

    from fricjax.fuzzy import FuzzyParams, Gaussian, Triangular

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
    """A rigid :class:`fricjax.plant.Joint` with the identified inertia, bias and friction.

    ``model``: ``"lugre"`` (static map + ``sigma0``), ``"stribeck"`` (static map) or ``"fuzzy"``
    (the eq. 9 model). ``overrides`` replace any other field of ``Joint`` (limits, sensor...).
    """
    from fricjax.plant import Joint

    fr = {"lugre": params_to_lugre, "stribeck": params_to_stribeck, "fuzzy": params_to_fuzzy}[
        model
    ](params)
    return Joint(
        inertia=float(params["inertia"]), friction=fr, bias=float(params["bias"])
    )._replace(**overrides)
