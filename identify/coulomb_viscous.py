"""``fricjax identify --model coulomb-viscous``: the plain Coulomb + viscous map
``F(v) = fc_+ + fv v`` (v > 0), ``-(fc_- + fv |v|)`` (v < 0) fitted by linear least squares on
the steady segments the Stribeck fit used, replacing the Stribeck curve (``fs = fc``) and the
fuzzy model's levels on the same nodes (``alpha_i`` from eq. 8 with the identified ``sigma0``).
Units: N m, N m s/rad (N, N s/m for a prismatic axis)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from fricjax.errors import DataError, message
from fricjax.friction import StribeckParams
from fricjax.fuzzy import fuzzy_from_stribeck, stribeck_level


def fit_coulomb_viscous(velocity, friction):
    """``(fc_pos, fc_neg, fv)`` minimizing ``sum (F_i - model(v_i))^2`` over segments with
    velocities ``v_i`` and mean friction ``F_i`` (both signs needed)."""
    v = np.asarray(velocity, float)
    f = np.asarray(friction, float)
    pos, neg = v > 0, v < 0
    if not pos.any() or not neg.any():
        raise DataError(
            message(
                "--model coulomb-viscous",
                "steady segments in both directions",
                f"{int(pos.sum())} positive, {int(neg.sum())} negative",
                "log constant-speed moves both ways",
            )
        )
    A = np.column_stack([pos.astype(float), -neg.astype(float), v])
    (fcp, fcn, fv), *_ = np.linalg.lstsq(A, f, rcond=None)
    return float(fcp), float(fcn), float(fv)


def apply_coulomb_viscous(params: dict) -> dict:
    """``params`` with the Stribeck block and fuzzy levels of the Coulomb + viscous fit."""

    segs = (params.get("quality") or {}).get("segments") or []
    fcp, fcn, fv = fit_coulomb_viscous([g["velocity"] for g in segs], [g["friction"] for g in segs])
    old = params["stribeck"]
    st = StribeckParams(fcp, fcn, fcp, fcn, float(old["vs"]), float(old["delta"]), fv)
    params["stribeck"] = {k: float(getattr(st, k)) for k in StribeckParams._fields}
    params["stribeck"]["model"] = "coulomb-viscous"
    fz = params["fuzzy"]
    nodes = jnp.asarray(fz["nodes"], float)
    new = fuzzy_from_stribeck(st, nodes, float(fz["sigma0"]))
    fz["alpha"] = np.asarray(new.alpha).tolist()
    fz["levels"] = np.asarray(stribeck_level(st, nodes)).tolist()
    fz["d0"] = fv
    return params
