"""The user's joint from a command's flags (application layer): :func:`load_joint` reads a
PARAMS file with the drive of ``--drive`` (else the file's, else the built-in joint's). The
joint's templates, baselines and plant block live in :mod:`fricjax.user_joint` (re-exported
here for the commands)."""

from __future__ import annotations

from fricjax.app.drive_cli import builtin_spec, resolve_drive
from fricjax.design.synthesize import params_from_json
from fricjax.io import reading
from fricjax.params import joint_from_params, load_params
from fricjax.user_joint import (  # noqa: F401 (the commands' names)
    PLANT_KEYS,
    design_template,
    identified_nodes,
    inertia_ratio,
    plant_block,
    proposed_start,
    scaled_baselines,
    scaled_proposed,
)


def load_joint(src, args=None):
    """``(joint, fuzzy)`` from a PARAMS file or its dict ``src`` (checked by the schema): the
    plant (identified mechanics and LuGre friction, :func:`joint_from_params`, with the drive of
    ``args``: ``--drive``, else the file's, else the built-in joint's) and the identified fuzzy
    model the controller runs (its nodes and ``alpha_i``)."""

    d = load_params(src, "PARAMS")  # the params schema: every defect one line
    spec = builtin_spec() if args is None else resolve_drive(args, d)[0]
    with reading("PARAMS", d):
        return joint_from_params(d, spec), params_from_json(d)[0]
