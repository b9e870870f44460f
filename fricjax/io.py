"""Small I/O helpers: atomic writes, JSON encoding of arrays and NamedTuples, the cheap checks of
input and output paths that every command runs before it computes anything, and the one CSV
reader (:func:`read_csv`: logs and references). The JSON files themselves are read and written
through :mod:`fricjax.formats`.

Outputs are written to a temporary file in the target folder and renamed into place, so that an
interrupted or failing command never leaves a half-written file. The file gets the permissions a
plain ``open()`` would give (``0o666`` less the user's umask), not ``mkstemp``'s ``0o600``.
Missing parent folders of an output are created (like ``mkdir -p``); the nearest existing one
must be a writable folder, which :func:`check_output_file` / :func:`check_output_dir` verify up
front. A command writing several files writes them all or none (:func:`write_all_atomic`). An
output path that is a symlink is written through: the link's target gets the new content and the
link stays. A temporary file is named ``.NAME.PID.RANDOM.tmp``; one left by a killed writer
(its pid gone) is removed by the next write of ``NAME``. Errors name the user's path.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import secrets
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from fricjax.errors import DataError, FricjaxError, message


def to_jsonable(obj):
    """Convert arrays, NumPy scalars and NamedTuples (recursively) to plain JSON types."""
    if hasattr(obj, "_asdict"):
        return {k: to_jsonable(v) for k, v in obj._asdict().items()}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (str, bool)) or obj is None:
        return obj
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    arr = np.asarray(obj)
    if arr.dtype == bool:
        return arr.tolist()
    if arr.ndim == 0:
        x = float(arr)
        return x if np.isfinite(x) else (None if np.isnan(x) else ("inf" if x > 0 else "-inf"))
    return [to_jsonable(v) for v in arr]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: A writer's temporary file for ``name``: ``.NAME.PID.RANDOM.tmp`` in the target's folder (the
#: pid lets the next write remove what a killed writer left).
_TMP = re.compile(r"\.(?P<name>.+)\.(?P<pid>[0-9]+)\.[A-Za-z0-9_]+\.tmp")
#: A temporary file of fricjax before pids were in the names (``mkstemp``'s), removed when older.
_OLD_TMP_AGE = 3600.0


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True  # this process's own (another thread's) write
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # alive under another user
        return True
    return True


def _remove_stale(path: Path) -> None:
    """Remove the temporary files of ``path`` that a writer killed mid-write left: those whose
    pid is gone, and old-style ones (no pid) older than :data:`_OLD_TMP_AGE` s."""

    try:
        names = os.listdir(path.parent)
    except OSError:
        return
    prefix = f".{path.name}."
    for n in names:
        if not (n.startswith(prefix) and n.endswith(".tmp")):
            continue
        m = _TMP.fullmatch(n)
        stale_pid = m is not None and m["name"] == path.name and not _alive(int(m["pid"]))
        p = path.parent / n
        try:
            if stale_pid or (m is None and time.time() - p.stat().st_mtime > _OLD_TMP_AGE):
                p.unlink()
        except OSError:
            pass


def output_target(path: str | os.PathLike) -> Path:
    """Where a write to ``path`` lands: a symlink's target (the link itself is kept, so ``--out``
    a link writes through it, as ``open(path, "w")`` would); any other path as given."""
    p = Path(path)
    return Path(os.path.realpath(p)) if p.is_symlink() else p


def write_all_atomic(items) -> list[Path]:
    """Write several files, all or none: ``items`` is ``[(path, write), ...]``; every
    ``write(tmp_path)`` runs first (each into a temporary file next to its target), and only
    when all succeeded are they renamed into place. A failure removes every temporary file and
    leaves the targets as they were. Missing parent folders are created; each file gets mode
    ``0o666 & ~umask``; a symlinked target is written through (:func:`output_target`). An
    ``OSError`` names the user's path, never the temporary file."""

    items = list(items)
    for path, _ in items:  # a folder in a target's place: refused before anything is written
        if output_target(path).is_dir():
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    mode = 0o666 & ~_umask()
    done: list[tuple[Path, Path, str]] = []
    try:
        for path, write in items:
            given = str(path)
            path = output_target(path)
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                _remove_stale(path)
                tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
                os.close(fd)
                done.append((tmp, path, given))
                os.chmod(tmp, mode)
                write(str(tmp))
            except OSError as err:
                raise _named(err, given) from None
        for tmp, path, given in done:
            try:
                os.replace(tmp, path)
            except OSError as err:
                raise _named(err, given) from None
    except BaseException:
        for tmp, _, _ in done:
            if os.path.lexists(tmp):
                os.unlink(tmp)
        raise
    return [Path(given) for _, _, given in done]


def _named(err: OSError, path: str) -> OSError:
    """``err`` with the user's ``path`` as its file name (not a temporary file's)."""
    return type(err)(err.errno, err.strerror or str(err), path)


def write_atomic(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` then rename ``tmp_path`` onto ``path`` (same folder, atomic):
    :func:`write_all_atomic` for one file (a symlink is written through; an error names
    ``path``; a killed writer's leftovers are removed)."""
    write_all_atomic([(path, write)])
    return Path(path)


def write_json_atomic(path: str | os.PathLike, obj, *, indent: int = 2) -> Path:
    """Write ``obj`` (converted by :func:`to_jsonable`) as JSON to ``path`` atomically."""
    text = json.dumps(to_jsonable(obj), indent=indent)

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text + "\n")

    return write_atomic(path, write)


def save_figure_atomic(fig, path: str | os.PathLike, **kwargs) -> Path:
    """Save a matplotlib figure atomically (format from the file suffix)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    return write_atomic(path, lambda tmp: fig.savefig(tmp, format=fmt, **kwargs))


# ------------------------------------------------------------------ checks before any work


def check_input_file(path: str | os.PathLike, what: str) -> Path:
    """Raise :class:`DataError` unless ``path`` is an existing, readable regular file.

    ``what`` names the argument in the message (e.g. ``"LOG"``, ``"--spec"``).
    """
    p = Path(path)
    if not p.exists():
        hint = "" if p.parent.is_dir() else f" (no folder {p.parent})"
        raise DataError(message(what, "an existing file", str(path), f"check the path{hint}"))
    if p.is_dir():
        raise DataError(
            message(what, "a file", f"{path} (a folder)", "pass a file inside it, not the folder")
        )
    try:
        with open(p, "rb") as f:
            f.read(1)
    except OSError as err:
        raise DataError(
            message(what, "a readable file", f"{path} ({err.strerror})", "check its permissions")
        ) from None
    return p


def _nearest_existing(p: Path) -> Path:
    p = Path(os.path.abspath(p))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_writable_folder(folder: Path, what: str, path) -> None:
    """The nearest existing ancestor of ``folder`` must be a folder we can create files in."""
    anc = _nearest_existing(folder)
    if not anc.is_dir():
        raise DataError(
            message(
                what,
                "a path inside a folder",
                f"{path} ({anc} is a file, not a folder)",
                "pass a path in an existing folder",
            )
        )
    try:  # the honest test (os.access is wrong for root, ACLs and read-only mounts)
        with tempfile.TemporaryFile(dir=anc):
            pass
    except OSError as err:
        import errno

        # a pseudo file system (/proc, /sys) answers ENOENT for a folder that exists
        reason = "no files can be created there" if err.errno == errno.ENOENT else err.strerror
        raise DataError(
            message(
                what,
                "a path in a writable folder",
                f"{path} ({anc}: {reason})",
                "pass a path in a folder you can write to",
            )
        ) from None


def check_output_file(path: str | os.PathLike, what: str = "--out") -> Path:
    """Raise :class:`DataError` unless a file can be written at ``path``: not an existing folder,
    its nearest existing parent a writable folder (missing parents are created at write time)."""
    p = Path(path)
    if str(path) == "" or p.is_dir():
        raise DataError(
            message(
                what,
                "a file name",
                f"{path} (a folder)" if str(path) else "''",
                f"pass a file, e.g. {p / 'out.json'}",
            )
        )
    _check_writable_folder(p.parent, what, path)
    return p


def check_output_dir(path: str | os.PathLike, what: str = "--out") -> Path:
    """Raise :class:`DataError` unless ``path`` is (or can be created as) a writable folder."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise DataError(
            message(what, "a folder", f"{path} (a file)", "pass a folder name (it is created)")
        )
    _check_writable_folder(p, what, path)
    return p


def check_outputs(folder: str | os.PathLike, names, what: str = "--out") -> None:
    """Raise :class:`DataError` unless the files ``names`` can all be written into ``folder``
    (:func:`check_output_dir`, and none of them an existing folder): checked before a long
    computation whose results would otherwise be lost."""
    check_output_dir(folder, what)
    for name in names:
        p = Path(folder) / name
        if output_target(p).is_dir():
            raise DataError(
                message(
                    what,
                    f"a folder where {', '.join(names)} can be written",
                    f"{folder} ({p} is a folder)",
                    "remove that folder or pass another --out",
                )
            )


@contextlib.contextmanager
def reading(what: str, data=None):
    """Turn the builtin ``ValueError``/``TypeError``/``KeyError`` that converting the fields of
    ``data`` (a loaded JSON object, read from ``what``) may raise into one-line
    :class:`DataError`\\ s naming the field when it can be found (``"abc"`` where a number
    belongs: ``what.inertia``). fricjax's own errors pass through unchanged."""

    try:
        yield
    except FricjaxError:
        raise
    except (ValueError, TypeError, KeyError, AttributeError, IndexError) as err:
        text = " ".join(str(err).split()) or type(err).__name__
        field = _locate(data, err)
        raise DataError(
            f"{what}{field}: {text}; fix the file (the formats are in docs/formats.md)"
        ) from err


def _locate(data, err) -> str:
    """The path of the leaf of ``data`` that the conversion error ``err`` names, or ''."""
    m = re.search(r"could not convert string to float: '(.*)'", str(err))
    if m is not None:
        target = m.group(1)
    elif isinstance(err, KeyError) and err.args:
        return f" (missing field {err.args[0]!r})"
    else:
        return ""

    def walk(obj, at):
        if isinstance(obj, dict):
            for k, v in obj.items():
                got = walk(v, f"{at}.{k}")
                if got:
                    return got
        elif isinstance(obj, list):
            for i, v in enumerate(obj):
                got = walk(v, f"{at}[{i}]")
                if got:
                    return got
        elif isinstance(obj, str) and obj == target:
            return at
        return ""

    return walk(data, "")


# ------------------------------------------------------------------ CSV


class NonNumeric(NamedTuple):
    """A CSV column that is not all numbers: its first bad data ``row`` (0-based) and ``value``."""

    row: int
    value: Any


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


#: The most data rows a CSV input may have (logs and references): about 8 minutes at 1 kHz,
#: far more than identification needs, and a bound on the memory a command uses.
MAX_ROWS = 500_000


def count_rows(path: str | os.PathLike) -> int:
    """The number of lines of ``path`` (read in 1 MiB blocks: bounded memory)."""
    n = 0
    last = b"\n"
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            n += block.count(b"\n")
            last = block[-1:]
    return n + (last != b"\n")


def read_csv(
    path: str | os.PathLike,
    header: str = "t,q,tau[,qd]",
    hint: str = " or map them with --columns t=...,q=...,tau=...",
    usecols=None,
) -> dict:
    """The columns of the CSV file ``path`` (a header row, then one sample per row; ``,`` or
    ``;`` separated) as ``{name: float64 array (n,)}``, empty cells ``nan``; a column holding a
    non-number is :class:`NonNumeric` (where and what). ``header`` names the expected columns in
    the messages (``hint`` follows the one of a header-less file; the defaults are a log's).
    ``usecols``: the names of the only columns to parse (the others are skipped, which bounds
    the memory); the returned dict's ``header`` attribute lists every column of the file. An
    empty file, a file of blank lines, a first row of numbers (no header), a column name given
    twice, more than :data:`MAX_ROWS` data rows or an unparsable file is a one-line
    :class:`fricjax.errors.DataError`."""
    import pandas as pd

    path = Path(path)
    if path.stat().st_size == 0:
        raise DataError(
            f"{path}: the file is empty; pass a CSV with a header row {header} "
            "and one sample per row"
        )
    with open(path, errors="replace") as f:
        first = next((line.strip() for line in f if line.strip()), "")
    if not first:
        raise DataError(
            f"{path}: the file has no data (only blank lines); pass a CSV with a "
            f"header row {header}"
        )
    sep = ";" if first.count(";") > first.count(",") else ","
    cells = [c.strip().strip('"') for c in first.replace(";", ",").split(",")]
    if all(_is_number(c) for c in cells if c):
        raise DataError(
            f"{path}: row 1 is numbers, not a header; add a header row naming the "
            f"columns ({header}){hint}"
        )
    names = [c.strip().strip('"') for c in first.split(sep)]
    seen: dict[str, int] = {}
    for i, c in enumerate(names):
        if c in seen:
            raise DataError(
                f"{path}: column {c!r} appears twice in the header (columns {seen[c] + 1} and "
                f"{i + 1}); rename or remove one of them"
            )
        seen[c] = i
    rows = count_rows(path) - 1
    if rows > MAX_ROWS:
        raise DataError(
            f"{path}: {rows} rows, more than the {MAX_ROWS} a log or reference may have "
            "(docs/formats.md); cut it to the part with motion or decimate it (a few minutes "
            "at 1 kHz are plenty)"
        )
    keep = None if usecols is None else {str(c) for c in usecols}
    try:
        df = pd.read_csv(
            path,
            sep=sep,
            skipinitialspace=True,
            usecols=None if keep is None else (lambda c: str(c).strip().strip('"') in keep),
        )
    except Exception as e:  # pandas parser errors carry their own line numbers
        raise DataError(
            f"{path}: cannot parse as CSV ({str(e).splitlines()[0]}); "
            "pass a comma-separated file with a header row"
        ) from None
    out = Columns(frame_columns(df, str(path), allow_empty=keep is not None))
    out.header = names
    return out


class Columns(dict):
    """:func:`read_csv`'s columns; ``header``: every column name of the file, in order."""

    header: list


def frame_columns(df, source: str, allow_empty: bool = False) -> dict:
    """The columns of a pandas ``DataFrame`` as :func:`read_csv` returns them (``source`` names
    it in messages); no data row is a :class:`fricjax.errors.DataError` (no column as well,
    unless ``allow_empty``: the caller names the missing ones)."""
    out = {}
    for c in df.columns:
        col = df[c]
        name = str(c).strip()
        try:
            out[name] = col.to_numpy(dtype=float, na_value=np.nan)
        except (ValueError, TypeError):
            vals = col.to_numpy()
            bad = next((i for i, x in enumerate(vals) if not _is_number(str(x))), 0)
            out[name] = NonNumeric(bad, vals[bad])
    if not out and allow_empty:
        return out
    if not out or len(df) == 0:
        raise DataError(f"{source}: no data rows after the header; pass a log with samples")
    return out
