"""Tuning of controller gains: one entry point, :func:`tune` (``method="trust-region"``,
``"nelder-mead"``, ``"cma"`` or ``"best"``), one result, :class:`TuneResult`; problems from
:func:`build_problem` (the gradient tuner's) or :func:`scale_problem` (log-scales of gain fields,
the fair comparison's); training plants from :func:`draw_plants`; the cost in
:mod:`fricjax.tune.cost`."""

from fricjax.tune.api import METHODS, tune
from fricjax.tune.derivative_free import ScaleProblem, scale_gains, scale_problem
from fricjax.tune.plants import Plants, draw_plants, plant_joints
from fricjax.tune.result import TuneResult
from fricjax.tune.tuner import Problem, TuneSettings, build_problem, tuned_to_json

__all__ = [
    "METHODS",
    "Plants",
    "Problem",
    "ScaleProblem",
    "TuneResult",
    "TuneSettings",
    "build_problem",
    "draw_plants",
    "plant_joints",
    "scale_gains",
    "scale_problem",
    "tune",
    "tuned_to_json",
]

# fricjax.tune(...) runs tune (fricjax._api, the top-level API)
from fricjax._api import callable_module  # noqa: E402

callable_module(__name__)
