"""Small I/O helpers: atomic writes and JSON encoding of arrays and NamedTuples.

Outputs are written to a temporary file in the target folder and renamed into place, so that an
interrupted or failing command never leaves a half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np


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


def write_atomic(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` then rename ``tmp_path`` onto ``path`` (same folder, atomic)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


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
