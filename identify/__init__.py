"""fricjax.identify: friction identification from logged joint data (issue 5).

Pipeline: :func:`load_log` -> :func:`prepare` -> :func:`identify` (:func:`fit_inertia`: J by
cross-validated robust inverse dynamics; static inverse-dynamics fit,
sigma0 from the reversals, the fuzzy model of eq. 9 fitted through its own ``lax.scan``,
uncertainty box) -> params JSON (:func:`load_params`, :func:`params_to_joint`). See
``docs/identify.md``.
"""

from fricjax.params import (
    FORMAT,
    load_params,
    params_to_fuzzy,
    params_to_joint,
    params_to_load,
    params_to_lugre,
    params_to_stribeck,
)

from .assemble import uncertainty_box
from .dynamic import (
    DynamicFit,
    auto_nodes,
    effective_samples,
    fit_fuzzy,
    fit_sigma0,
    profile_halfwidth,
    refine_nodes,
    simulate_fuzzy,
)
from .experiment import Experiment, identification_experiment, write_reference
from .inertia import InertiaFit, fit_inertia
from .log import Log, load_log
from .pipeline import Identification, identify
from .prepare import (
    Prepared,
    Reversal,
    Segment,
    StribeckData,
    auto_cutoff,
    butter_filtfilt,
    find_constant_velocity,
    find_reversals,
    prepare,
    segment_stats,
)
from .static import IdimResult, Rows, StaticFit, fit_static, idim_ls, idim_predict

__all__ = [
    "FORMAT",
    "DynamicFit",
    "Experiment",
    "InertiaFit",
    "IdimResult",
    "Identification",
    "Log",
    "Prepared",
    "Reversal",
    "Rows",
    "Segment",
    "StaticFit",
    "StribeckData",
    "auto_cutoff",
    "auto_nodes",
    "butter_filtfilt",
    "find_constant_velocity",
    "find_reversals",
    "fit_fuzzy",
    "fit_inertia",
    "identification_experiment",
    "write_reference",
    "effective_samples",
    "fit_sigma0",
    "profile_halfwidth",
    "refine_nodes",
    "fit_static",
    "identify",
    "idim_ls",
    "idim_predict",
    "load_log",
    "load_params",
    "prepare",
    "params_to_fuzzy",
    "params_to_joint",
    "params_to_load",
    "params_to_lugre",
    "params_to_stribeck",
    "segment_stats",
    "simulate_fuzzy",
    "uncertainty_box",
]

# fricjax.X(...) runs X's main function (fricjax._api, the top-level API)
from fricjax._api import callable_module  # noqa: E402

callable_module(__name__)
