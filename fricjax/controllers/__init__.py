"""Controllers, each an ``(init, step)`` pair over NamedTuple gains (paper Fig. 2 and Fig. 5).

Factories are cached, so ``pd() is pd()``: the simulator is compiled once per controller kind.

Error convention: ``e = q - q_ref``, ``e_dot = qd - qd_ref`` (docs/design.md point 3); the paper's
error is ``e_p = q_ref - q = -e``. The friction terms of the observer (``alpha(v)``, ``+v``,
``d0 v``) and the memberships use the *measured* joint velocity ``v = obs.qd``.

* :func:`pd` (Fig. 5, m = 0): ``tau = -kp e - kd e_dot + J_n qdd_ref``.
* :func:`dob` (Fig. 5, m = 1): the PD plus a disturbance observer on the nominal model
  ``J_n s^2 + f_v s`` with a binomial Q-filter ``(w_c / (s + w_c))^order``.
* :func:`proposed` (eq. 10 to 12, Fig. 2): the fuzzy friction observer with the virtual control
  ``tau*`` and ``tau = lambda tau* + F_hat``. Which signs of the printed equations are used is a
  :class:`Reading` (docs/controllers.md shows which readings are stable, and why the default
  ``"consistent"`` is the one the paper's numbers fit).

Bad gains are caught by :func:`validate_gains` (the ``*_gains`` constructors call it), before
anything is traced.

Every kind (pd, dob, proposed, fuzzy_ff and any other registered) is one
:class:`fricjax.controllers.registry.Kind` in :mod:`fricjax.controllers.registry`, which the
serialization, validation, tuner, sampled model, C export and CLI read.
"""

from __future__ import annotations

from fricjax.controllers import kinds as _kinds  # noqa: F401 (registers the built-in kinds)
from fricjax.controllers import registry
from fricjax.controllers.dob_control import DOBGains, dob, dob_cutoff_limit
from fricjax.controllers.fuzzy_observer import (
    READINGS,
    ProposedGains,
    Reading,
    fuzzy_from_dict,
    observer_terms,
    proposed,
)
from fricjax.controllers.pd_control import PDGains, pd
from fricjax.controllers.presets import KAPPA_BAND, TABLE2_L, TABLE2_PD, dob_gains, table2_proposed
from fricjax.controllers.serialize import (
    controller_for,
    controller_from_dict,
    gains_from_dict,
    gains_to_dict,
)
from fricjax.controllers.validation import validate_gains

__all__ = [
    "PDGains",
    "TABLE2_PD",
    "pd",
    "DOBGains",
    "dob",
    "dob_gains",
    "ProposedGains",
    "Reading",
    "READINGS",
    "proposed",
    "observer_terms",
    "table2_proposed",
    "TABLE2_L",
    "KAPPA_BAND",
    "validate_gains",
    "dob_cutoff_limit",
    "gains_to_dict",
    "gains_from_dict",
    "fuzzy_from_dict",
    "controller_for",
    "controller_from_dict",
    "registry",
]
