"""Monte Carlo robustness sweeps: every controller on every perturbed joint, by ``vmap``.

A sweep draws ``N`` joints (and sensors, and references) from a :class:`Spec` of distributions
around a nominal joint, runs every controller of a set on every sample with the single
closed-loop :func:`fricjax.simulate.simulate` under ``vmap``, and reduces each run to a few
scalars (RMS and max error over the scored window, peak torque, torque chatter, status).

Reproducibility. Sample ``i`` is drawn from ``fold_in(PRNGKey(seed), i)`` and each parameter from
``fold_in(key_i, id)``, ``id`` its fixed position in :data:`PARAMETERS`: a sample's values do not
depend on ``N``, on the chunk size, on the device count or on which other parameters the spec
lists. Every controller sees the same joint and the same torque-noise sequence of a sample
(common random numbers), so the comparison between controllers is paired.

Scale. The runs axis (samples x controllers) is sharded over the local devices with a 1-D
:class:`jax.sharding.Mesh` and processed in fixed-size chunks (the last one padded, so that one
compiled program serves the whole sweep and memory stays bounded for any ``N``). Every controller
is fused into one (a per-run index selects its torque), so the plant is compiled once for the
whole controller set. Across hosts each process evaluates a contiguous block of sample indices
and the blocks are gathered (``docs/sweep.md``).
"""

from __future__ import annotations

from fricjax.sweep.outputs import csv_rows, write_outputs
from fricjax.sweep.plots import plot_sweep
from fricjax.sweep.runner import (
    DIVERGED,
    FINITE,
    FUSE_BELOW_RUNS,
    SATURATED,
    STATUS_NAMES,
    RunMetrics,
    SweepResult,
    default_chunk,
    fused,
    run_metrics,
    run_sweep,
)
from fricjax.sweep.sampling import (
    ValidSpec,
    draw_samples,
    nominal_value,
    perturb,
    support,
    validate_spec,
)
from fricjax.sweep.specs import (
    DEFAULT_PARAMETERS,
    PARAMETERS,
    Dist,
    Spec,
    default_spec,
    identified_spec,
    lognormal,
    normal,
    relative,
    spec_from_json,
    spec_to_json,
    uniform,
)
from fricjax.sweep.statistics import influential, p_beats, spearman, summarize

__all__ = [
    "PARAMETERS",
    "Dist",
    "uniform",
    "normal",
    "lognormal",
    "relative",
    "Spec",
    "DEFAULT_PARAMETERS",
    "default_spec",
    "identified_spec",
    "spec_from_json",
    "spec_to_json",
    "nominal_value",
    "perturb",
    "support",
    "ValidSpec",
    "validate_spec",
    "draw_samples",
    "FINITE",
    "SATURATED",
    "DIVERGED",
    "STATUS_NAMES",
    "fused",
    "RunMetrics",
    "run_metrics",
    "SweepResult",
    "FUSE_BELOW_RUNS",
    "default_chunk",
    "run_sweep",
    "spearman",
    "p_beats",
    "summarize",
    "csv_rows",
    "influential",
    "plot_sweep",
    "write_outputs",
]

# private names that tests/benchmarks read as sweep.<name>
# fricjax.X(...) runs X's main function (fricjax._api, the top-level API)
from fricjax._api import callable_module  # noqa: E402
from fricjax.sweep.runner import _paper_reference_jnp as _paper_reference_jnp
from fricjax.sweep.sampling import _NOISE_STREAM as _NOISE_STREAM
from fricjax.sweep.sampling import _draw_all as _draw_all

callable_module(__name__)
