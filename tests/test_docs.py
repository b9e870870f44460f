"""Meta-tests of the documentation: docstrings with units/shapes, and docs/cli.md vs the parser.

The docstring rule, precisely:

* public modules: every module of ``fricjax``, ``fricjax.identify`` and ``fricjax.tune`` and of
  their subpackages, no part of whose name starts with ``_``; public objects: the names in the
  module's ``__all__`` (if it has one), else every name not starting with ``_``; only functions
  and classes *defined in* that module count (re-exports are checked where they are defined);
* every public module, function and class has a docstring; a NamedTuple's must be written, not
  the automatic ``Name(field, ...)``;
* a function **takes arrays or physical quantities** when one of its parameters is annotated
  as an array (``jax.Array``, ``np.ndarray``, ``ArrayLike``) or is named in
  :data:`ARRAY_NAMES` (the paper's signals and matrices, and the physical settings that carry a
  unit); its docstring must then state a unit (:data:`UNIT`, e.g. ``[rad/s]``, ``N m``, ``Hz``,
  ``1/s``, ``SI``) or a shape (:data:`SHAPE`, e.g. ``(n,)``, ``(m, n, n)``, ``shape``,
  ``scalar``);
* a NamedTuple with a field annotated ``float`` or as an array must state a unit or shape in its
  docstring or in the field comments of its source (the optax convention of writing the unit
  beside each field).
"""

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import fricjax.identify
import fricjax.tune
import pytest

import fricjax

#: Parameter names that denote arrays or physical quantities with a unit.
ARRAY_NAMES = frozenset(
    """v q qd qdd tau t x z e e_dot nodes alpha levels K P A B C D B1 B2 C1 D1 D2 w velocity
    inertia sigma0 d0 dt cutoff cutoff_hz counts_per_rev amplitude frequency velocities gamma
    max_pole fc fs vs dsigma0 dd0 u qd_filt q_meas beta y""".split()
)
#: A unit: a bracketed one (``[rad]``, ``[N m s/rad]``, ``[1/s]``, ``[-]``) or a unit word.
UNIT = re.compile(r"\[(?:rad|N|m|s|Hz|kg|1/s|-)[^\]]*\]|\b(?:rad|N m|Hz|kg|SI)\b|1/s")
#: A shape: a tuple with a comma (``(n,)``, ``(m, n, n)``) or the words shape / scalar.
SHAPE = re.compile(r"\(\s*(?:[A-Za-z_]\w*|\d+)\s*,[^()]*\)|\bshapes?\b|\bscalars?\b")
_ARRAY_ANNOTATIONS = ("Array", "ndarray", "ArrayLike")


def public_modules() -> list[str]:
    names = []
    for pkg in (fricjax, fricjax.identify, fricjax.tune):
        # subpackages too (fricjax.design.lmi is one): their modules are where objects are defined
        for m in pkgutil.walk_packages(pkg.__path__, prefix=f"{pkg.__name__}."):
            if not any(part.startswith("_") for part in m.name.split(".")):
                names.append(m.name)
    return names


def public_objects(modname: str):
    mod = importlib.import_module(modname)
    names = getattr(mod, "__all__", None) or [n for n in dir(mod) if not n.startswith("_")]
    for name in names:
        obj = getattr(mod, name, None)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == modname:
            yield name, obj


def _states_unit_or_shape(text: str) -> bool:
    return bool(UNIT.search(text) or SHAPE.search(text))


def _takes_arrays(fn) -> list[str]:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return []
    return [
        name
        for name, p in params.items()
        if name in ARRAY_NAMES or any(a in str(p.annotation) for a in _ARRAY_ANNOTATIONS)
    ]


def _has_float_fields(cls) -> bool:
    ann = getattr(cls, "__annotations__", {})
    return any(
        "float" in str(a) or any(x in str(a) for x in _ARRAY_ANNOTATIONS) for a in ann.values()
    )


def _problems(modname: str) -> list[str]:
    out = []
    mod = importlib.import_module(modname)
    if not (mod.__doc__ or "").strip():
        out.append(f"{modname}: no module docstring")
    for name, obj in public_objects(modname):
        where = f"{modname}.{name}"
        doc = inspect.getdoc(obj) or ""
        if inspect.isclass(obj) and hasattr(obj, "_fields"):
            if not doc or doc.startswith(f"{name}("):
                out.append(f"{where}: NamedTuple without a written docstring")
            elif _has_float_fields(obj) and not _states_unit_or_shape(inspect.getsource(obj)):
                out.append(f"{where}: float/array fields without a unit or shape")
            continue
        if not doc:
            out.append(f"{where}: no docstring")
            continue
        if inspect.isfunction(obj):
            takes = _takes_arrays(obj)
            if takes and not _states_unit_or_shape(doc):
                out.append(f"{where}: takes {takes} but states no unit or shape")
    return out


@pytest.mark.parametrize("modname", public_modules())
def test_docstrings_state_units_or_shapes(modname):
    problems = _problems(modname)
    assert not problems, "\n".join(problems)


def test_the_rule_catches_a_bad_docstring():
    def bad(v, nodes):
        """Blend the nodes."""

    def good(v, nodes):
        """Blend: ``v`` [rad/s], ``nodes`` ``(n,)``."""

    assert _takes_arrays(bad) == ["v", "nodes"] and not _states_unit_or_shape(bad.__doc__)
    assert _states_unit_or_shape(good.__doc__)
    assert not _states_unit_or_shape("Returns the result (see the docs).")
    for ok in ("force [N m]", "shape (n, 3)", "a rate in 1/s", "[-]", "(m, n, n)", "a scalar"):
        assert _states_unit_or_shape(ok), ok


def test_public_modules_found():
    mods = public_modules()
    for m in (
        "fricjax.friction",
        "fricjax.design.lmi",
        "fricjax.identify.pipeline",
        "fricjax.sweep",
        "fricjax.interop",
        "fricjax.plainjson",
    ):
        assert m in mods


# ------------------------------------------------------------------------------------------
# docs/cli.md


def test_cli_reference_matches_the_parser():
    from fricjax.app._docs import cli_markdown

    DOC_PATH = Path(__file__).resolve().parents[1] / "docs" / "cli.md"

    generated = cli_markdown()
    committed = DOC_PATH.read_text()
    assert committed == generated, "docs/cli.md is stale: run `python -m fricjax.app._docs`"


def test_cli_reference_covers_every_subcommand_and_option():
    from fricjax.app._docs import _subparsers, cli_markdown
    from fricjax.app.cli import build_parser

    parser = build_parser()
    text = cli_markdown(parser)
    subs = _subparsers(parser)
    assert subs, "no subcommands registered"
    for name, sub in subs.items():
        assert f"## fricjax {name}\n" in text
        section = text.split(f"## fricjax {name}\n", 1)[1].split("\n## ", 1)[0]
        for action in sub._actions:
            for opt in action.option_strings:
                if opt not in ("-h", "--help"):
                    assert f"`{opt}`" in section, (name, opt)
        assert "**Exit codes.**" in section and "**Outputs.**" in section


def test_cli_reference_refuses_an_undocumented_subcommand():
    import argparse

    from fricjax.app._docs import cli_markdown

    parser = argparse.ArgumentParser(prog="fricjax", description="x")
    sub = parser.add_subparsers()
    sub.add_parser("brand-new", help="not in fricjax.app._docs.IO")
    with pytest.raises(KeyError, match="brand-new"):
        cli_markdown(parser)
