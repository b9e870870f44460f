"""Every JSON file fricjax reads or writes: its tag, its schema, one reader that validates, one
writer. docs/formats.md describes the fields; this module is where they are checked, against
the schemas of :mod:`fricjax.schemas` (pure data).

Kinds (:data:`SCHEMAS`): ``params`` (``fricjax identify``), ``controller`` (``fricjax
synthesize``), ``tuned`` (``fricjax tune``), ``tuned_gains`` and ``tuned_v2`` (the fair
comparisons' presets), ``controllers`` (``fricjax demo``'s set for ``fricjax sweep``),
``sweep_summary`` (``fricjax sweep``'s ``summary.json``), ``checkpoint`` (``fricjax tune
--checkpoint``), ``drive`` (``drive.json``), ``demo_results`` (``fricjax demo``'s
``results.json``) and ``gains`` (a bare gains block, read only).

* :func:`read` ``(kind, path_or_dict)`` parses (:func:`read_json`), checks the tag and every
  field the schema names, and raises a one-line error (``what.field: expected X, got Y; fix``,
  :func:`fricjax.errors.message`) of the kind's class (:class:`fricjax.errors.DataError`,
  :class:`fricjax.errors.CheckpointError` for checkpoints) at the first defect.
* :func:`write` ``(kind, path, obj)`` adds the tag (or refuses another one) and writes atomically
  (:func:`fricjax.io.write_json_atomic`).
* :func:`check` validates one value against one rule (a gains block, a sub-block);
  :func:`require` is the one required-keys check of every dict reader.

A schema is pure data: an object rule ``{"fields": {name: rule}, "optional": {name: rule}}``
(``"closed": True`` refuses other fields, ``"null": True`` allows ``null``, ``"same_length"``
names fields of equal length); ``{"each": rule, "min": k}`` a list; ``{"values": rule}`` an
object of any keys; ``{"enum": (...)}`` one of some values; or a rule name (:data:`EXPECTED`):
``num`` (a number, or ``"inf"``/``"-inf"``/``"nan"`` as :func:`fricjax.io.to_jsonable` writes
them), ``int``, ``bool``, ``str``, ``obj``, ``list``, ``any``; ``vec`` (a list of numbers,
``(n,)``), ``mat`` (a list of equal rows, ``(m, n)``), ``nums`` (numbers nested any deep); a
trailing ``n`` (``vecn``) allows ``null`` elements, a leading ``?`` (``?num``) a ``null`` value;
``gains`` a gains block (:data:`GAINS`, by its ``"kind"``; ``gains:pd`` implies ``"kind": "pd"``).

This file imports only the standard library and numpy (and :mod:`fricjax.errors` and
:mod:`fricjax.schemas`, which import nothing), so :mod:`fricjax.plainjson` loads it by path on a
machine without JAX; loaded alone, it loads ``errors.py`` and ``schemas.py`` beside it the same
way. Only :func:`write` needs the package.

Over 500 lines: the one validating reader and writer of every file kind, and their rules.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import sys

import numpy as np

if __package__:  # imported as fricjax.formats
    from fricjax import errors, schemas
else:  # loaded alone by path (fricjax.plainjson without the package, possibly without JAX)

    def _beside(name: str):
        import importlib.util
        import sys

        key = f"_fricjax_{name}"
        if key not in sys.modules:
            here = os.path.dirname(os.path.abspath(__file__))
            spec = importlib.util.spec_from_file_location(key, os.path.join(here, f"{name}.py"))
            mod = importlib.util.module_from_spec(spec)
            sys.modules[key] = mod
            spec.loader.exec_module(mod)
        return sys.modules[key]

    errors = _beside("errors")
    schemas = _beside("schemas")

DataError, ParameterError, CheckpointError = (
    errors.DataError,
    errors.ParameterError,
    errors.CheckpointError,
)
message = errors.message

#: A number in a JSON input beyond this magnitude is refused as absurd (no fricjax quantity in SI
#: units comes near it; it would overflow the solvers' squares).
JSON_ABSURD = 1e30
#: The deepest nesting of lists and objects a JSON input may have (fricjax writes at most 6).
JSON_MAX_DEPTH = 64
#: The strings that stand for a non-finite number (how fricjax writes infinities).
NONFINITE = frozenset({"inf", "+inf", "-inf", "infinity", "+infinity", "-infinity", "nan"})

#: What each rule name expects, as an error message says it.
EXPECTED = {
    "num": "a number",
    "pos": "a number > 0 (finite)",
    "nonneg": "a number >= 0 (finite)",
    "int": "an integer",
    "bool": "true or false",
    "str": "a string",
    "obj": "a JSON object",
    "list": "a list",
    "any": "a value",
    "vec": "a list of numbers",
    "vecn": "a list of numbers (or nulls)",
    "mat": "a list of equal-length rows of numbers",
    "matn": "a list of equal-length rows of numbers (or nulls)",
    "nums": "numbers (nested lists)",
    "numsn": "numbers (nested lists, nulls allowed)",
    "gains": "a gains block (an object with a 'kind')",
}

# the schemas (fricjax/schemas.py), by the names every reader uses
GAINS, SCHEMAS, DRIVE = schemas.GAINS, schemas.SCHEMAS, schemas.DRIVE
CERTIFICATE, SAMPLED, SAMPLED_CERTIFICATE = (
    schemas.CERTIFICATE,
    schemas.SAMPLED,
    schemas.SAMPLED_CERTIFICATE,
)
KIND_OF_TAG = {s["tag"]: k for k, s in SCHEMAS.items() if s["tag"]}


def tag(kind: str) -> str | None:
    """The format tag of ``kind`` (``"fricjax.params/1"``, ...), None for the untagged ``gains``."""
    return SCHEMAS[kind]["tag"]


# ------------------------------------------------------------------ reading


def read_json(path, what: str, *, error=None):
    """Load the JSON file ``path`` (``what`` names it in messages; a ``Traversable`` of
    ``importlib.resources`` works too), refusing what fricjax never writes: NaN or Infinity
    literals and numbers beyond :data:`JSON_ABSURD` in magnitude. Every defect is one line of
    class ``error`` (default :class:`fricjax.errors.DataError`)."""
    error = error or DataError
    try:
        if isinstance(path, (str, os.PathLike)):
            with open(path, encoding="utf-8") as f:
                text = f.read()
        else:
            text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        folder = os.path.dirname(os.path.abspath(str(path)))
        hint = "" if os.path.isdir(folder) else f" (no folder {folder})"
        raise error(message(what, "an existing file", str(path), f"check the path{hint}")) from None
    except IsADirectoryError:
        raise error(
            message(what, "a file", f"{path} (a folder)", "pass a file inside it, not the folder")
        ) from None
    except UnicodeDecodeError:
        raise error(
            message(what, "a UTF-8 JSON text file", f"{path} (binary)", "pass the JSON file")
        ) from None
    except OSError as err:
        raise error(
            message(what, "a readable file", f"{path} ({err.strerror})", "check its permissions")
        ) from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as err:
        raise error(
            message(what, "valid JSON", f"{path} ({err.msg} at line {err.lineno})", "fix the file")
        ) from None
    except RecursionError:
        obj = None  # nested beyond Python's parser: refused just below
    except ValueError as err:  # an integer literal of more digits than Python converts
        raise error(
            message(
                what,
                f"numbers of magnitude below {JSON_ABSURD:g}",
                f"{path} (an integer of more than {sys.get_int_max_str_digits()} digits)"
                if "integer string conversion" in str(err)
                else f"{path} ({' '.join(str(err).split())[:80]})",
                "fix the file",
            )
        ) from None
    if obj is None and text.strip() != "null" or _depth_over(obj, JSON_MAX_DEPTH):
        raise error(
            message(
                what,
                f"JSON nested at most {JSON_MAX_DEPTH} levels deep",
                f"{path} (nested deeper)",
                "pass the file fricjax wrote (docs/formats.md)",
            )
        )
    bad = _bad_number(obj, "")
    if bad is not None:
        raise error(
            message(
                f"{what}{bad[0]}",
                f"a finite number of magnitude below {JSON_ABSURD:g}",
                bad[1],
                "fix the file (fricjax writes non-finite values as the strings 'inf'/'-inf')",
            )
        )
    return obj


def _depth_over(obj, limit: int) -> bool:
    """Whether ``obj``'s lists and objects nest more than ``limit`` levels (iterative: a
    hostile depth never reaches Python's recursion limit)."""
    stack = [(obj, 1)]
    while stack:
        o, d = stack.pop()
        if isinstance(o, (dict, list)):
            if d > limit:
                return True
            stack.extend((v, d + 1) for v in (o.values() if isinstance(o, dict) else o))
    return False


def _bad_number(obj, at: str):
    if isinstance(obj, dict):
        items = ((f"{at}.{k}", v) for k, v in obj.items())
    elif isinstance(obj, list):
        items = ((f"{at}[{i}]", v) for i, v in enumerate(obj))
    else:
        number = isinstance(obj, (int, float)) and not isinstance(obj, bool)
        ok = not number or abs(obj) <= JSON_ABSURD  # False for nan, inf; exact for any int
        return None if ok else (at, obj)
    for where, v in items:
        got = _bad_number(v, where)
        if got is not None:
            return got
    return None


def kind_of(d) -> str | None:
    """The kind of a parsed file: by its tag, else (a file written before kinds had tags) by its
    shape: a ``"kind"``: a bare ``gains`` block; ``"gains"``: ``tuned_gains``;
    ``"controllers"``: ``controllers`` (``tuned_v2`` if its entries are ``{"nominal", "robust"}``
    pairs); ``"controller"``, ``"K"`` or ``"sampled"``: ``controller``. None for anything else
    (an unknown tag included)."""
    if not isinstance(d, dict):
        return None
    if "format" in d:
        return KIND_OF_TAG.get(d["format"])
    if "kind" in d:
        return "gains"
    if isinstance(d.get("gains"), dict):
        return "tuned_gains"
    if isinstance(d.get("controllers"), dict):
        v2 = any(isinstance(e, dict) and "robust" in e for e in d["controllers"].values())
        return "tuned_v2" if v2 else "controllers"
    if any(k in d for k in ("controller", "K", "sampled")):
        return "controller"
    return None


def read(kind, src, *, what: str | None = None, need=(), only=None, arrays: bool = False):
    """The validated dict of a file of ``kind`` (or of one of the kinds of a tuple, told apart
    by :func:`kind_of`) from a path or an already parsed dict.

    ``what`` names the file in messages (default the kind's name); ``need``: fields this reader
    needs beyond the schema's required ones (e.g. :data:`CERTIFICATE`); ``only``: check just
    these fields (each required), not the tag nor the rest (a reader that needs a part);
    ``arrays``: return a copy with every ``num`` field a float (``null`` -> ``nan``, ``"inf"``
    -> ``inf``) and every array field a float64 ``numpy.ndarray`` of its shape, e.g.
    ``fuzzy.nodes`` ``(n,)``.
    """
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    first = SCHEMAS[kinds[0]]
    what = what or first["what"]
    err = getattr(errors, first.get("error", "DataError"))
    if isinstance(src, dict):
        d = src
    elif isinstance(src, (str, os.PathLike)) or hasattr(src, "read_text"):
        d = read_json(src, what, error=err)
    else:
        raise err(
            message(what, "a path or a dict", type(src).__name__, "pass the JSON file's path")
        )
    if not isinstance(d, dict):
        raise err(message(what, "a JSON object", type(d).__name__, first["fix"]))
    if len(kinds) > 1:
        k = kind_of(d)
        if k not in kinds:
            names = " or ".join(SCHEMAS[x]["what"] for x in kinds)
            got = d.get("format") if "format" in d else sorted(d)[:8]
            raise err(message(what, f"a {names} file", got, first["fix"]))
        s = SCHEMAS[k]
    else:
        s = first
    fix = s["fix"]
    if only is not None:
        sch = s["schema"]
        rules = {**sch.get("fields", {}), **sch.get("optional", {})}
        require(d, only, what, fix, error=err)
        for name in only:
            check(rules.get(name, "any"), d[name], f"{what}.{name}", fix, error=err)
        return d
    t = s["tag"]
    if t is not None and (s.get("tag_required") or "format" in d) and d.get("format") != t:
        fix_tag = f"pass a file written by {s['by']}"
        raise err(message(f"{what}.format", repr(t), d.get("format"), fix_tag))
    require(d, need, what, fix, error=err)
    check(s["schema"], d, what, fix, error=err)
    return convert(s["schema"], d) if arrays else d


def require(d, keys, where: str, fix: str = 'add "{key}" to {where}', *, error=None) -> None:
    """Raise ``error`` (default :class:`fricjax.errors.DataError`) unless ``d`` is a dict holding
    every key of ``keys``: ``where.key: expected a value, got nothing (missing key); fix``
    (``fix`` may name ``{key}`` and ``{where}``)."""
    error = error or DataError
    if not isinstance(d, dict):
        raise error(message(where, "a JSON object", type(d).__name__, "see docs/formats.md"))
    for k in keys:
        if k not in d:
            how = fix.replace("{key}", str(k)).replace("{where}", where)
            raise error(f"{where}.{k}: expected a value, got nothing (missing key); {how}")


# ------------------------------------------------------------------ the rules


def is_number(value) -> bool:
    """A JSON number (not a bool), a numpy scalar or 0-d array, or a string of :data:`NONFINITE`."""
    if isinstance(value, bool):
        return False
    if isinstance(value, numbers.Real):
        return True
    if isinstance(value, str):
        return value.strip().lower() in NONFINITE
    kind = getattr(getattr(value, "dtype", None), "kind", "")
    return getattr(value, "ndim", None) == 0 and kind in ("f", "i", "u")


def _bad_leaf(x, at: str, null: bool, depth):
    """``(at, value)`` of the first element of ``x`` that is not a number (or null), or of a
    level whose nesting is not ``depth`` (1: a list of numbers, 2: of equal rows, None: any)."""
    if hasattr(x, "ndim") and hasattr(x, "dtype") and not isinstance(x, (list, tuple)):
        ok = x.dtype.kind in "fiu" and (depth is None or x.ndim == depth)
        return None if ok else (at, x)
    if not isinstance(x, (list, tuple)):
        return None if is_number(x) or (null and x is None) else (at, x)
    if depth == 2 and len({len(r) if isinstance(r, (list, tuple)) else -1 for r in x}) > 1:
        return at, x
    for i, v in enumerate(x):
        if depth is not None and depth > 1 and not isinstance(v, (list, tuple)):
            return f"{at}[{i}]", v
        if depth == 1 and isinstance(v, (list, tuple)):
            return f"{at}[{i}]", v
        got = _bad_leaf(v, f"{at}[{i}]", null, None if depth is None else depth - 1)
        if got is not None:
            return got
    return None


def _finite_at_least(x, low: float, strict: bool) -> bool:
    if not is_number(x) or isinstance(x, str):
        return False
    v = float(x)
    return math.isfinite(v) and (v > low if strict else v >= low)


_SIMPLE = {
    "num": is_number,
    "pos": lambda x: _finite_at_least(x, 0.0, True),
    "nonneg": lambda x: _finite_at_least(x, 0.0, False),
    "int": lambda x: isinstance(x, numbers.Integral) and not isinstance(x, bool),
    "bool": lambda x: isinstance(x, bool),
    "str": lambda x: isinstance(x, str),
    "obj": lambda x: isinstance(x, dict),
    "list": lambda x: isinstance(x, list),
    "any": lambda x: True,
}
_ARRAYS = {"vec": 1, "mat": 2, "nums": None}


def check(rule, value, at: str, fix: str = "see docs/formats.md", *, error=None) -> None:
    """Raise ``error`` (default :class:`fricjax.errors.DataError`), one line naming the field
    ``at``, the value and ``fix``, unless ``value`` follows ``rule`` (a schema or a rule name:
    module docstring)."""
    error = error or DataError
    if isinstance(rule, dict):
        _check_compound(rule, value, at, fix, error)
        return
    if rule.startswith("?"):
        if value is None:
            return
        rule = rule[1:]
    name, _, implied = rule.partition(":")
    base = name[:-1] if name.endswith("n") and name[:-1] in _ARRAYS else name
    if base in _ARRAYS:
        if isinstance(value, (str, dict, bool)) or not hasattr(value, "__len__"):
            raise error(message(at, EXPECTED[name], value, fix))
        bad = _bad_leaf(value, at, base != name, _ARRAYS[base])
        if bad is not None:
            where, got = bad
            expected = EXPECTED[name] if where == at else EXPECTED["num"]
            raise error(message(where, expected, got, fix))
    elif name == "gains":
        require(value, () if implied else ("kind",), at, fix, error=error)
        k = value.get("kind", implied)
        if k not in GAINS:
            raise error(
                message(
                    f"{at}.kind",
                    " or ".join(repr(g) for g in GAINS),
                    k,
                    "set kind to the controller the gains belong to",
                )
            )
        _check_compound(GAINS[k], value, at, fix, error)
    elif not _SIMPLE[name](value):
        # a value that is no number at all is told so; a number out of range gets the range
        shown = "num" if name in ("pos", "nonneg") and not is_number(value) else name
        raise error(message(at, EXPECTED[shown], value, fix))


def _check_compound(rule: dict, value, at: str, fix: str, error) -> None:
    if "enum" in rule:
        if value not in rule["enum"]:
            raise error(message(at, " or ".join(map(str, rule["enum"])), value, fix))
        return
    if value is None and rule.get("null"):
        return
    if "each" in rule:
        if not isinstance(value, list) or len(value) < rule.get("min", 0):
            expected = "a non-empty list" if rule.get("min") else "a list"
            raise error(message(at, expected, value, fix))
        for i, v in enumerate(value):
            check(rule["each"], v, f"{at}[{i}]", fix, error=error)
        return
    if not isinstance(value, dict):
        raise error(message(at, "a JSON object", type(value).__name__, fix))
    if "values" in rule:
        for k, v in value.items():
            check(rule["values"], v, f"{at}.{k}", fix, error=error)
        return
    fields, optional = rule.get("fields", {}), rule.get("optional", {})
    require(value, fields, at, fix, error=error)
    if rule.get("closed"):
        extra = sorted(set(value) - set(fields) - set(optional))
        if extra:
            known = sorted(set(fields) | set(optional))
            raise error(message(at, f"fields among {known}", extra, "remove them"))
    for k, r in (*fields.items(), *optional.items()):
        if k in value:
            check(r, value[k], f"{at}.{k}", fix, error=error)
    same = [k for k in rule.get("same_length", ()) if k in value]
    if len({len(value[k]) for k in same}) > 1:
        lens = {k: len(value[k]) for k in same}
        raise error(message(at, f"{' and '.join(same)} of one length", lens, fix))


# ------------------------------------------------------------------ numbers and arrays


def number(value) -> float:
    """A JSON number, ``null`` or ``"inf"`` as a float scalar (``null`` -> ``nan``)."""
    return math.nan if value is None else float(value)


def array(x) -> np.ndarray:
    """A (nested) JSON list of numbers as a float64 array, any shape; ``null`` -> ``nan``,
    ``"inf"`` -> ``inf``."""
    if isinstance(x, list):
        return np.array([array(v) for v in x], dtype=float) if x else np.zeros(0)
    return np.asarray(number(x), dtype=float)


def convert(rule, value):
    """``value`` (valid for ``rule``) with its ``num`` fields as floats and array fields as
    float64 arrays (:func:`array`, any shape), recursively; other fields as they are."""
    if isinstance(rule, str):
        name = rule.lstrip("?").partition(":")[0]
        if value is None and rule.startswith("?"):
            return None
        if name in ("num", "pos", "nonneg"):
            return number(value)
        if name.rstrip("n") in _ARRAYS:
            return array(value)
        if name == "gains":
            return convert(GAINS[value.get("kind", rule.partition(":")[2])], value)
        return value
    if not isinstance(value, dict) or "enum" in rule:
        return [convert(rule["each"], v) for v in value] if "each" in rule else value
    if "values" in rule:
        return {k: convert(rule["values"], v) for k, v in value.items()}
    rules = {**rule.get("fields", {}), **rule.get("optional", {})}
    return {k: convert(rules[k], v) if k in rules else v for k, v in value.items()}


# ------------------------------------------------------------------ writing


def write(kind: str, path, obj: dict):
    """Write ``obj`` as the file of ``kind`` at ``path`` atomically
    (:func:`fricjax.io.write_json_atomic`): its tag first if it has none; another tag is refused.
    Returns the path."""
    from fricjax.io import write_json_atomic

    t = SCHEMAS[kind]["tag"]
    if not isinstance(obj, dict):
        raise DataError(message(kind, "a dict", type(obj).__name__, "pass the file's content"))
    if t is not None and obj.get("format", t) != t:
        raise DataError(message(f"{kind}.format", repr(t), obj["format"], "write it as its kind"))
    if t is not None and "format" not in obj:
        obj = {"format": t, **obj}
    return write_json_atomic(path, obj)


__all__ = [
    "SCHEMAS",
    "GAINS",
    "CERTIFICATE",
    "SAMPLED_CERTIFICATE",
    "JSON_ABSURD",
    "tag",
    "read",
    "read_json",
    "kind_of",
    "write",
    "check",
    "require",
    "is_number",
    "number",
    "array",
    "convert",
]
