"""The curated top-level API (``import fricjax as fj``), resolved on first use.

``fj.simulate``, ``fj.identify``, ``fj.synthesize``, ``fj.tune``, ``fj.sweep`` and the models and
controllers a script needs are attributes of the package, listed once in :data:`API` (name ->
``(module, attribute)``). They are imported when first read (PEP 562's module ``__getattr__``),
so ``import fricjax`` stays light: the numpy-only readers (:mod:`fricjax.plainjson`) work
without JAX, and ``fricjax --help`` does not load cvxpy.

Four names are packages or modules as well as verbs (``fricjax.simulate``, ``fricjax.identify``,
``fricjax.tune``, ``fricjax.sweep``): each is made callable (:func:`callable_module`), so
``fj.identify(log)`` runs the pipeline while ``fricjax.identify.fit_inertia`` and ``from
fricjax.identify import load_log`` keep working, whichever is used first.
"""

from __future__ import annotations

import importlib
import sys
import types

#: name -> (module, attribute); attribute ``None``: the module itself (a callable one).
API = {
    # simulation
    "simulate": ("fricjax.simulate", None),
    "simulate_batch": ("fricjax.batch", "simulate_batch"),
    "rms_error": ("fricjax.simulate", "rms_error"),
    "Controller": ("fricjax.simulate", "Controller"),
    "Observation": ("fricjax.simulate", "Observation"),
    "Trajectory": ("fricjax.simulate", "Trajectory"),
    "score": ("fricjax.metrics", "score"),
    # the joint, its sensor and references
    "Joint": ("fricjax.plant", "Joint"),
    "paper_joint": ("fricjax.plant", "paper_joint"),
    "Sensor": ("fricjax.sensor", "Sensor"),
    "Reference": ("fricjax.reference", "Reference"),
    "paper_reference": ("fricjax.reference", "paper_reference"),
    "constant_velocity": ("fricjax.reference", "constant_velocity"),
    # friction models
    "StribeckParams": ("fricjax.friction", "StribeckParams"),
    "DahlParams": ("fricjax.friction", "DahlParams"),
    "LuGreParams": ("fricjax.friction", "LuGreParams"),
    "FuzzyParams": ("fricjax.fuzzy", "FuzzyParams"),
    "fuzzy_from_stribeck": ("fricjax.fuzzy", "fuzzy_from_stribeck"),
    "steady_state": ("fricjax.friction", "steady_state"),
    # controllers
    "pd": ("fricjax.controllers", "pd"),
    "dob": ("fricjax.controllers", "dob"),
    "proposed": ("fricjax.controllers", "proposed"),
    "fuzzy_ff": ("fricjax.controllers.feedforward", "fuzzy_ff"),
    "PDGains": ("fricjax.controllers", "PDGains"),
    "DOBGains": ("fricjax.controllers", "DOBGains"),
    "ProposedGains": ("fricjax.controllers", "ProposedGains"),
    "FuzzyFFGains": ("fricjax.controllers.feedforward", "FuzzyFFGains"),
    "TABLE2_PD": ("fricjax.controllers", "TABLE2_PD"),
    "table2_proposed": ("fricjax.controllers", "table2_proposed"),
    "dob_gains": ("fricjax.controllers", "dob_gains"),
    "controller_for": ("fricjax.controllers", "controller_for"),
    # the steps of the method
    "identify": ("fricjax.identify", None),
    "load_log": ("fricjax.identify", "load_log"),
    "load_params": ("fricjax.identify", "load_params"),
    "synthesize": ("fricjax.design.synthesize", "synthesize_sampled_controller"),
    "tune": ("fricjax.tune", None),
    "sweep": ("fricjax.sweep", None),
    "Spec": ("fricjax.sweep", "Spec"),
    "Dist": ("fricjax.sweep", "Dist"),
}

#: callable module -> the function a call runs (its attribute of the same module)
CALLS = {
    "fricjax.simulate": "simulate",
    "fricjax.identify": "identify",
    "fricjax.tune": "tune",
    "fricjax.sweep": "run_sweep",
}


class _CallableModule(types.ModuleType):
    """A module whose call runs one of its functions (:data:`CALLS`)."""

    def __call__(self, *args, **kwargs):
        return getattr(self, CALLS[self.__name__])(*args, **kwargs)


def callable_module(name: str) -> None:
    """Make the module ``name`` (already in ``sys.modules``) callable; called at the end of
    each module of :data:`CALLS` (a module's class may be replaced, Python >= 3.5)."""
    sys.modules[name].__class__ = _CallableModule


def resolve(name: str):
    """The object of the top-level name ``name`` (imported now); AttributeError if unknown."""
    try:
        mod, attr = API[name]
    except KeyError:
        raise AttributeError(f"module 'fricjax' has no attribute {name!r}") from None
    m = importlib.import_module(mod)
    return m if attr is None else getattr(m, attr)
