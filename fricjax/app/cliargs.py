"""Argument types for the ``fricjax`` subcommands: every flag value is checked when the command
line is parsed, before any work, and a bad one ends in one line naming the flag, the value and the
fix (``argument --sigma0: expected a number > 0, got -1.0; pass ...``), exit code 2.

Use them as ``argparse`` ``type=`` callables::

    p.add_argument("--sigma0", type=number(gt=0, unit="N m/rad"))
    p.add_argument("--nodes", type=number_list(increasing=True))
    p.add_argument("--out", type=output_file)

Numbers are finite and below :data:`ABSURD` in magnitude unless a bound says otherwise; ``nan``,
``inf`` and ``1e300`` are refused.
"""

from __future__ import annotations

import argparse
import math

from fricjax.errors import FricjaxError, ParameterError, message, plain
from fricjax.io import check_input_file, check_output_dir, check_output_file

#: No flag value in SI units comes near this magnitude.
ABSURD = 1e12


def _fail(expected: str, got, fix: str):
    raise argparse.ArgumentTypeError(f"expected {expected}, got {plain(got)}; {fix}")


def _bounds_text(gt, ge, lt, le) -> str:
    parts = []
    if gt is not None:
        parts.append(f"> {gt:g}")
    if ge is not None:
        parts.append(f">= {ge:g}")
    if lt is not None:
        parts.append(f"< {lt:g}")
    if le is not None:
        parts.append(f"<= {le:g}")
    return " and ".join(parts)


def number(*, gt=None, ge=None, lt=None, le=None, integer=False, unit="", example=None):
    """An ``argparse`` type: a finite number (an integer if ``integer``) within the bounds
    ``gt < x``, ``ge <= x``, ``x < lt``, ``x <= le`` (each optional) and below :data:`ABSURD` in
    magnitude; ``unit`` and ``example`` go into the message."""
    what = "an integer" if integer else "a number"
    bounds = _bounds_text(gt, ge, lt, le)
    expected = f"{what}{' ' + bounds if bounds else ''}{' [' + unit + ']' if unit else ''}"
    if example is None:
        lo = gt if gt is not None else ge
        example = (lo + 1 if integer else (lo or 0) + 1.0) if lo is not None else 1
    fix = f"pass e.g. {example}"

    def convert(text: str):
        try:
            x = int(text) if integer else float(text)
        except ValueError:
            _fail(expected, text, fix)
        if not math.isfinite(x) or abs(x) > ABSURD:
            _fail(f"a finite {expected[2:] if expected.startswith('a ') else expected}", x, fix)
        if (
            (gt is not None and not x > gt)
            or (ge is not None and not x >= ge)
            or (lt is not None and not x < lt)
            or (le is not None and not x <= le)
        ):
            _fail(expected, x, fix)
        return x

    convert.__name__ = "integer" if integer else "number"
    return convert


def number_list(*, increasing=False, min_len=1, example="-0.1,0,0.1"):
    """An ``argparse`` type: comma-separated finite numbers (``increasing``: strictly)."""
    expected = "comma-separated finite numbers" + (", strictly increasing" if increasing else "")

    def convert(text: str):
        parts = [p.strip() for p in text.split(",") if p.strip()]
        try:
            xs = [float(p) for p in parts]
        except ValueError:
            _fail(expected, text, f"pass e.g. {example}")
        if len(xs) < min_len:
            _fail(f"at least {min_len} {expected}", text, f"pass e.g. {example}")
        if not all(math.isfinite(x) and abs(x) <= ABSURD for x in xs):
            _fail(expected, text, f"pass e.g. {example}")
        if increasing and any(b <= a for a, b in zip(xs, xs[1:])):
            _fail(expected, text, f"sort them and remove repeats, e.g. {example}")
        return xs

    convert.__name__ = "numbers"
    return convert


def _wrap(check, *args):
    try:
        return check(*args)
    except FricjaxError as err:
        text = str(err)
        # the check's own message starts with the argument name; argparse adds it again
        raise argparse.ArgumentTypeError(text.split(": ", 1)[1] if ": " in text else text) from None


def checked(parse):
    """An ``argparse`` type from ``parse(text)``, a function that raises a
    :class:`fricjax.errors.FricjaxError` for a bad value (its message then ends the parse)."""

    def convert(text: str):
        return _wrap(parse, text)

    convert.__name__ = getattr(parse, "__name__", "value")
    return convert


def input_file(text: str) -> str:
    """An ``argparse`` type: an existing, readable regular file (returned as given)."""

    _wrap(check_input_file, text, "file")
    return text


def output_file(text: str) -> str:
    """An ``argparse`` type: a path where a file can be written (not a folder; its nearest
    existing parent a writable folder; missing parents are created when it is written)."""

    _wrap(check_output_file, text, "--out")
    return text


def output_dir(text: str) -> str:
    """An ``argparse`` type: a folder that exists or can be created, and is writable."""

    _wrap(check_output_dir, text, "--out")
    return text


def refuse_flags(flags, when: str, belongs: str, fix: str) -> None:
    """One-line :class:`fricjax.errors.ParameterError` for the first of ``flags`` (``(name,
    value, unset)`` triples) that was given although ``when`` rules it out (it belongs to
    ``belongs``)."""

    for flag, value, unset in flags:
        if value != unset:
            raise ParameterError(
                message(flag, f"no value with {when} (it belongs to {belongs})", value, fix)
            )
