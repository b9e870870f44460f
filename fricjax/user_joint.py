"""An identified joint as the commands and :mod:`fricjax.design_chain` use it: the starts and
baselines scaled to the joint, the nodes its certificate covers and the plant block of its files
(layer 1; ``fricjax.app.user_joint`` adds the flags).

* :func:`proposed_start`, :func:`scaled_baselines`, :func:`design_template`: the gains a
  synthesis or search starts from on it (:func:`fricjax.params.joint_from_params`: the joint).
* :func:`identified_nodes`: the nodes every kind's certificate covers on the joint.
* :func:`plant_block`: the compact copy of a params file (``"plant"`` in controller.json /
  tuned.json) with the drive used, so ``sweep`` needs no other file.
* :func:`scaled_baselines`: Table II's PD (and the DOB on it) with ``k_p``, ``k_d`` scaled by
  ``J / J_builtin``: the same closed-loop bandwidth on the user's inertia.
"""

from __future__ import annotations

from fricjax.controllers import registry
from fricjax.controllers.dob_control import dob
from fricjax.controllers.load_ff import with_load
from fricjax.controllers.pd_control import pd
from fricjax.controllers.presets import (
    TABLE2_DOB_CUTOFF,
    TABLE2_PD,
    dob_gains,
    nominal_of,
    table2_proposed,
)
from fricjax.drivespec import drive_to_json
from fricjax.plant import paper_joint, total_inertia

PLANT_KEYS = (
    "format",
    "kind",
    "units",
    "inertia",
    "bias",
    "stribeck",
    "sigma0",
    "fuzzy",
    "uncertainty",
    "drive",
    "reference",
    "load",
)


def plant_block(params: dict, spec) -> dict:
    """The params keys a sweep needs, with ``"drive"`` the drive actually used (``spec``)."""

    out = {k: params[k] for k in PLANT_KEYS if k in params}
    out["drive"] = drive_to_json(spec)
    return out


def identified_nodes(params: dict) -> tuple:
    """The identified fuzzy model's nodes [rad/s] (m/s prismatic): the operating nodes every
    kind's sampled certificate covers on this joint (a PD or DOB has no nodes of its own; the
    paper's seven would be the built-in joint's speeds, not this one's)."""

    return tuple(float(v) for v in params["fuzzy"]["nodes"])


def scaled_baselines(joint):
    """``{"pd": (pd(), gains), "dob": (dob(), gains)}`` scaled to ``joint``'s inertia, each with
    the feed-forward of the joint's position-dependent load (:mod:`fricjax.controllers.load_ff`;
    none where it has none)."""

    r = float(total_inertia(joint)) / float(total_inertia(paper_joint()))
    g = TABLE2_PD._replace(kp=TABLE2_PD.kp * r, kd=TABLE2_PD.kd * r)
    fr = joint.friction
    fv = float(getattr(getattr(fr, "stribeck", fr), "fv", 0.0))
    dg = dob_gains(
        g.kp, g.kd, float(total_inertia(joint)), fv, TABLE2_DOB_CUTOFF, delay=float(joint.delay)
    )
    g, dg = with_load(g, joint.load), with_load(dg, joint.load)
    return {"pd": (pd(), g), "dob": (dob(), dg)}, r


def scaled_proposed(fuzzy, r: float):
    """Table II's proposed gains carried onto ``fuzzy`` on a joint ``r`` times the built-in
    inertia: ``k_p``, ``k_d`` times ``r`` (the same bandwidth), ``k_z`` and ``kappa'_i`` times
    ``s = sigma0 / sigma0_builtin`` and ``l_i`` divided by ``s`` (the same observer dynamics in
    the friction state ``z``, whose force is ``sigma0 z``). On the built-in joint ``r = s = 1``:
    Table II. Uncertified unless a certificate says otherwise."""
    s = float(fuzzy.sigma0) / float(paper_joint().friction.sigma0)
    g = table2_proposed(fuzzy, k_p=1.8 * r, k_d=0.14 * r)
    return g._replace(k_z=g.k_z * s, l=g.l / s, kappa_prime=g.kappa_prime * s)


def inertia_ratio(inertia: float) -> float:
    """``inertia / J_builtin`` [-] for a total ``inertia`` [kg m^2, or kg for a prismatic axis]."""

    return float(inertia) / float(total_inertia(paper_joint()))


def proposed_start(fuzzy, ratio):
    """Table II's gains on the identified fuzzy model, carried to the joint's scale
    (:func:`fricjax.app.user_joint.scaled_proposed`) only when its inertia is far from the
    built-in joint's: near it (within 2x) Table II's own gains are the start the certificate and
    its restoration are known to handle, on a far one they saturate."""
    return table2_proposed(fuzzy) if 0.5 <= ratio <= 2.0 else scaled_proposed(fuzzy, ratio)


def _registry_template(kind: str, joint, fuzzy):
    """The preset of a registered ``kind`` (:mod:`fricjax.controllers.registry`) on the joint's
    identified model, its two feedback gains carried to the joint's scale (times the inertia
    ratio: the same bandwidth, as :func:`scaled_baselines`)."""

    k = registry.get(kind, "preset", what="--kind")
    n = nominal_of(joint)
    g = k.preset(n._replace(fuzzy=fuzzy) if fuzzy is not None else n)
    if k.feedback is None:
        return g
    r = inertia_ratio(n.inertia)
    return g._replace(**{f: float(getattr(g, f)) * r for f in k.feedback})


def design_template(kind: str, joint, fuzzy=None):
    """The gains the sampled synthesis holds (all but ``K``) for ``kind`` on a user's ``joint``:
    :func:`proposed_start` on its identified ``fuzzy`` model, or :func:`scaled_baselines`,
    each with the acceleration feed-forward of the joint's total inertia (as the built-in
    joint's :func:`fricjax.design.synthesize.sampled_template`); the PD and DOB also with the
    viscous feed-forward ``ff_viscous`` of the identified viscous term (the fair comparison's
    structure: ``J qdd_ref + f_v qd_ref``, docs/design.md point 13); every kind with a load
    field also with the feed-forward of the joint's identified position-dependent load
    (:mod:`fricjax.controllers.load_ff`, at the measured position; none where it has none); the
    DOB with ``observer_ff = "reference"`` (docs/controllers.md: on EMPS, tuned, 1.8x below
    the measured-motion observer; on the built-in joint the two are within their noise)."""

    J = float(total_inertia(joint))
    if kind == "proposed":
        g = proposed_start(fuzzy, inertia_ratio(J))._replace(ff_inertia=J)
        return with_load(g, joint.load)
    if kind not in ("pd", "dob"):  # another registered kind: its preset, feedback scaled by J
        return with_load(_registry_template(kind, joint, fuzzy), joint.load)
    base, _ = scaled_baselines(joint)
    fr = joint.friction
    fv = float(getattr(getattr(fr, "stribeck", fr), "fv", 0.0))
    g = base[kind][1]._replace(ff_inertia=J, ff_viscous=fv)
    # the strongest DOB known on an identified joint: its observer subtracts the reference's
    # nominal model (EMPS, tuned: held-out median 1.10e-6 m against 1.94e-6 m measured)
    return g._replace(observer_ff=1.0) if kind == "dob" else g
