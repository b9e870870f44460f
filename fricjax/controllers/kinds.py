"""The built-in controller kinds, each declared once (:mod:`fricjax.controllers.registry`):
pd, dob, proposed and fuzzy_ff (whose adaptive variant is the same kind with ``gamma > 0``).

A new kind is one more ``register(Kind(...))`` like these, in its own module (docs/architecture.md,
"Add a controller").
"""

from __future__ import annotations

from fricjax import formats
from fricjax.controllers import c_steps, feedforward, presets, serialize, validation
from fricjax.controllers.dob_control import DOBGains, dob, dob_lti, dob_outer
from fricjax.controllers.fuzzy_observer import ProposedGains, proposed, proposed_lti, proposed_outer
from fricjax.controllers.pd_control import PDGains, pd, pd_lti
from fricjax.controllers.registry import Kind, register

__all__ = ["PD", "DOB", "PROPOSED", "FUZZY_FF"]

_FF = {"ff_inertia": "kg m^2", "ff_viscous": "N m s/rad", "ff_load": "N m"}

PD = register(
    Kind(
        name="pd",
        gains=PDGains,
        units={"kp": "N m/rad", "kd": "N m s/rad", **_FF},
        doc="PD with acceleration and viscous feed-forward (Fig. 5, m = 0)",
        controller=lambda order=2, reading="consistent": pd(),
        to_dict=serialize.pd_to_dict,
        from_dict=serialize.pd_from_dict,
        validate=validation.validate_pd,
        schema=formats.GAINS["pd"],
        preset=presets.pd_preset,
        tuned=lambda g: (("kp", "log"), ("kd", "log")),
        tunable=("kp", "kd", "ff_inertia", "ff_viscous"),
        feedback=formats.GAINS["pd"]["feedback"],
        lti=pd_lti,
        c_step=c_steps.pd_c,
        load="ff_load",
        nonneg=("kp", "kd", "ff_inertia", "ff_viscous"),
    )
)

DOB = register(
    Kind(
        name="dob",
        gains=DOBGains,
        units={
            "kp": "N m/rad",
            "kd": "N m s/rad",
            "inertia": "kg m^2",
            "fv": "N m s/rad",
            "cutoff": "Hz",
            "ff_inertia": "kg m^2",
            "delay": "samples",
            "ff_viscous": "N m s/rad",
            "ff_load": "N m",
            "observer_ff": "-",
        },
        doc="PD plus a disturbance observer on J_n s^2 + f_v s (Fig. 5, m = 1)",
        controller=lambda order=2, reading="consistent": dob(order),
        to_dict=serialize.dob_to_dict,
        from_dict=serialize.dob_from_dict,
        validate=validation.validate_dob,
        schema=formats.GAINS["dob"],
        preset=presets.dob_preset,
        tuned=lambda g: (("kp", "log"), ("kd", "log"), ("cutoff", "log")),
        tunable=("kp", "kd", "cutoff", "inertia", "ff_inertia", "ff_viscous"),
        feedback=formats.GAINS["dob"]["feedback"],
        lti=dob_lti,
        outer=("cutoff", dob_outer),
        c_step=c_steps.dob_c,
        load="ff_load",
        nonneg=("kp", "kd", "inertia", "fv", "cutoff", "ff_inertia", "ff_viscous"),
    )
)

PROPOSED = register(
    Kind(
        name="proposed",
        gains=ProposedGains,
        units={
            "k_p": "N m/rad",
            "k_d": "N m s/rad",
            "k_z": "N m/rad",
            "lam": "-",
            "l": "rad/(N m s)",
            "kappa": "1/s",
            "kappa_prime": "N m/rad",
            "fuzzy": "FuzzyParams",
            "ff_inertia": "kg m^2",
            "ff_load": "N m",
        },
        doc="the paper's fuzzy friction observer with state feedback (eq. 10 to 12)",
        controller=lambda order=2, reading="consistent": proposed(reading),
        to_dict=serialize.proposed_to_dict,
        from_dict=serialize.proposed_from_dict,
        validate=validation.validate_proposed,
        schema=formats.GAINS["proposed"],
        preset=presets.proposed_preset,
        tuned=lambda g: (
            ("l", "linear"),
            ("k_p", "log"),
            ("k_d", "log"),
            ("k_z", "log"),
            ("kappa_prime", "log"),
        ),
        tunable=("l", "k_p", "k_d", "k_z", "kappa_prime", "ff_inertia"),
        feedback=formats.GAINS["proposed"]["feedback"],
        lti=proposed_lti,
        outer=("k_z", proposed_outer),
        c_step=c_steps.proposed_c,
        load="ff_load",
        nonneg=("k_p", "k_d", "k_z", "lam", "kappa_prime", "ff_inertia"),
    )
)

FUZZY_FF = register(
    Kind(
        name="fuzzy_ff",
        gains=feedforward.FuzzyFFGains,
        units={
            "k_p": "N m/rad",
            "k_d": "N m s/rad",
            "cutoff": "Hz",
            "inertia": "kg m^2",
            "theta": "-",
            "fuzzy": "FuzzyParams",
            "ff_inertia": "kg m^2",
            "delay": "samples",
            "gamma": "1/(rad s)",
            "theta_min": "-",
            "theta_max": "-",
            "f_scale": "N m",
            "lead": "s",
            "ff_load": "N m",
        },
        doc="the fuzzy model on the reference as feed-forward, a DOB on the residual "
        "(adaptive Coulomb scale with gamma > 0)",
        controller=lambda order=2, reading="consistent": feedforward.fuzzy_ff(order),
        to_dict=feedforward.fuzzy_ff_to_dict,
        from_dict=feedforward.fuzzy_ff_from_dict,
        validate=feedforward.validate_fuzzy_ff,
        schema=formats.GAINS["fuzzy_ff"],
        preset=feedforward.fuzzy_ff_preset,
        tuned=feedforward.fuzzy_ff_tuned,
        tunable=("k_p", "k_d", "cutoff", "ff_inertia", "theta", "gamma"),
        feedback=formats.GAINS["fuzzy_ff"]["feedback"],
        lti=feedforward.fuzzy_ff_lti,
        outer=("cutoff", feedforward.fuzzy_ff_outer),
        c_step=c_steps.fuzzy_ff_c,
        load="ff_load",
        nonneg=(
            "k_p",
            "k_d",
            "cutoff",
            "inertia",
            "theta",
            "ff_inertia",
            "gamma",
            "f_scale",
            "lead",
        ),
    )
)
