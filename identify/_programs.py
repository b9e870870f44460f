"""identify's jitted programs traced once per shape, not once per process.

JAX's persistent compilation cache keys an executable on the lowered program, so a warm
``fricjax identify`` still traced and lowered its four programs (the static L-BFGS, the sigma0
search, the fuzzy fit's Gauss-Newton pieces, the model simulation) before it could read them:
1 to 3 s of a warm run on the shared 2-core machine (docs/performance.md). :func:`traced_once`
keeps each program's traced form, a :mod:`jax.export` artifact (the StableHLO module and its
signature, pickled), in the compilation cache's folder (``exports/``), keyed on what
determines the trace: the function, its static arguments, the shapes and dtypes of the
others, the versions of jax, jaxlib and optax and a hash of fricjax's and identify's source
files. A later process loads it (milliseconds); the executable of the small wrapper that
calls it comes from the persistent cache as before. With the compilation cache off
(``FRICJAX_CACHE=0``), a static argument without a stable description, or a program that
cannot be exported, the plain ``jax.jit`` runs. Entries are written to a temporary file and
renamed (never half-written), so processes sharing the folder are safe.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import os
import pickle
import tempfile
from pathlib import Path

import jax

_SOURCE: list = []


def _source_hash() -> str:
    """sha256 of every ``.py`` file of the fricjax and identify packages (computed once)."""
    if not _SOURCE:
        import fricjax

        h = hashlib.sha256()
        roots = sorted({Path(fricjax.__file__).parent, Path(__file__).parent})
        for root in roots:
            for p in sorted(root.rglob("*.py")):
                h.update(str(p.relative_to(root)).encode())
                h.update(p.read_bytes())
        _SOURCE.append(h.hexdigest())
    return _SOURCE[0]


@functools.cache
def _versions() -> str:
    import jaxlib
    import optax

    return f"jax {jax.__version__} jaxlib {jaxlib.__version__} optax {optax.__version__}"


def _stable(x) -> str:
    """A description of a static argument that is the same in every process: functions by
    module, qualified name and the values they close over; other values by ``repr``."""
    if callable(x) and hasattr(x, "__code__"):
        cells = ", ".join(_stable(c.cell_contents) for c in (x.__closure__ or ()))
        return f"<fn {x.__module__}.{x.__qualname__} ({cells})>"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{k!r}: {_stable(v)}" for k, v in x.items()) + "}"
    if type(x) in (tuple, list):
        return type(x).__name__ + "(" + ", ".join(_stable(v) for v in x) + ")"
    return repr(x)


def _folder() -> Path | None:
    d = jax.config.jax_compilation_cache_dir
    return Path(d) / "exports" if d else None


def _serialize(exp) -> bytes:
    """The :class:`jax.export.Exported`'s fields, pickled (its own ``serialize`` needs the
    ``flatbuffers`` package, not a dependency of fricjax; its VJP closure is not kept)."""
    fields = {f.name: getattr(exp, f.name) for f in dataclasses.fields(exp)}
    fields.pop("_get_vjp", None)
    return pickle.dumps(fields, protocol=pickle.HIGHEST_PROTOCOL)


def _load(path: Path):
    """The :class:`jax.export.Exported` written at ``path``, or None (missing, or unreadable:
    exported again)."""
    try:
        return jax.export.Exported(**pickle.loads(path.read_bytes()), _get_vjp=None)
    except Exception:  # noqa: BLE001  (any failure: trace it again, as without the file)
        return None


#: Most entries kept in ``exports/`` (the oldest beyond it are removed when one is written;
#: JAX's own size bound does not see this folder). An entry is 5 to 30 kB.
MAX_ENTRIES = 256


def _store(path: Path, blob: bytes) -> None:
    """Write ``blob`` at ``path`` through a temporary file and a rename; keep at most
    :data:`MAX_ENTRIES` entries in the folder."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)
        entries = sorted(path.parent.glob("*.jaxexport"), key=lambda p: p.stat().st_mtime)
        for old in entries[: max(0, len(entries) - MAX_ENTRIES)]:
            old.unlink(missing_ok=True)
    except OSError:  # a cache is an optimization: a read-only folder must not stop identify
        pass


def traced_once(static_argnames=()):
    """``jax.jit(fn, static_argnames=...)`` whose traced program is kept across processes
    (module docstring). ``fn`` must return an array or a tuple of arrays."""
    static_argnames = (static_argnames,) if isinstance(static_argnames, str) else static_argnames

    def deco(fn):
        jitted = jax.jit(fn, static_argnames=static_argnames)
        sig = inspect.signature(fn)
        names = list(sig.parameters)
        dynamic = [n for n in names if n not in static_argnames]
        programs: dict = {}

        @functools.wraps(fn)
        def call(*args, **kwargs):
            folder = _folder()
            if folder is None:
                return jitted(*args, **kwargs)
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            static = {n: bound.arguments[n] for n in static_argnames}
            leaves, tree = jax.tree_util.tree_flatten([bound.arguments[n] for n in dynamic])
            avals = [jax.typeof(x) for x in leaves]
            desc = _stable(static)
            key = hashlib.sha256(
                repr(
                    (fn.__module__, fn.__qualname__, desc, str(tree),
                     [(a.shape, str(a.dtype), a.weak_type) for a in avals],
                     _versions(), _source_hash(), jax.config.jax_enable_x64)
                ).encode()
            ).hexdigest()[:40]  # fmt: skip
            prog = programs.get(key)
            if prog is None and " at 0x" in desc:  # no stable key: plain jit
                programs[key] = prog = jitted
            if prog is None:
                path = folder / f"{fn.__name__}-{key}.jaxexport"
                exp = _load(path)
                if exp is None:

                    def flat(*xs):
                        dyn = jax.tree_util.tree_unflatten(tree, list(xs))
                        return fn(**dict(zip(dynamic, dyn)), **static)

                    specs = [jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=a.weak_type)
                             for a in avals]  # fmt: skip
                    try:
                        exp = jax.export.export(jax.jit(flat))(*specs)
                        blob = _serialize(exp)
                    except Exception:  # noqa: BLE001  (not exportable: the plain jit)
                        programs[key] = prog = jitted
                    else:
                        _store(path, blob)
                if prog is None:
                    programs[key] = prog = _caller(exp)
            if prog is jitted:
                return jitted(*args, **kwargs)
            return prog(*leaves)

        return call

    return deco


def _caller(exp):
    """The exported program as a jitted function of its flat arguments."""
    return jax.jit(lambda *xs: exp.call(*xs))


__all__ = ["traced_once"]
