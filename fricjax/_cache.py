"""JAX's persistent compilation cache, turned on by ``import fricjax``.

Every fricjax command compiles the same closed-loop scans on the same shapes; without a cache each
run compiled everything again (docs/performance.md has the cold and warm times). This sets JAX's
own cache (``jax_compilation_cache_dir``) to a folder in the platform's cache directory:

* ``$FRICJAX_CACHE`` if it names a folder; ``FRICJAX_CACHE=0`` (or ``false``, ``no``, ``off``)
  turns the cache off;
* else ``$XDG_CACHE_HOME/fricjax/jax`` (``~/.cache/fricjax/jax`` where ``XDG_CACHE_HOME`` is not
  set), ``~/Library/Caches/fricjax/jax`` on macOS, ``%LOCALAPPDATA%\\fricjax\\jax`` on Windows.

A cache folder the user configured for JAX itself (``JAX_COMPILATION_CACHE_DIR`` or
``jax.config``) wins: fricjax then changes nothing.

**Shared by several processes.** JAX writes an entry in place unless its eviction is on, so a
reader could see half an entry; with ``jax_compilation_cache_max_size`` set, every read and write
holds a file lock (the ``filelock`` package), which makes concurrent commands safe.
:data:`MAX_SIZE` bytes bound the folder (least recently used entries go first).
:data:`MIN_COMPILE_S`: computations that compile faster are not worth an entry.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: Largest size of the cache folder [bytes]; the least recently used entries are evicted.
MAX_SIZE = 2 * 1024**3
#: Compilations shorter than this [s] are not written (JAX's default is 1 s; most of the CLI's
#: scans compile in 0.2 to 1 s, which together are most of a command's start-up).
MIN_COMPILE_S = 0.1

_OFF = ("0", "false", "no", "off")


def cache_dir(environ=None, platform: str | None = None) -> Path | None:
    """The folder fricjax would use, or ``None`` when ``FRICJAX_CACHE`` turns the cache off.

    Pure apart from reading ``environ`` (default ``os.environ``) and the home folder."""
    env = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    v = env.get("FRICJAX_CACHE", "").strip()
    if v.lower() in _OFF:
        return None
    if v and v.lower() not in ("1", "true", "yes", "on"):
        return Path(v).expanduser()
    if platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    elif platform.startswith("win"):
        base = Path(env.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    else:
        base = Path(env.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "fricjax" / "jax"


def configure(jax) -> Path | None:
    """Point JAX's compilation cache at :func:`cache_dir` (see the module docstring).

    Returns the folder in use (the user's own where they set one), or ``None`` when off. A
    folder that cannot be created turns the cache off silently: a cache is an optimization, and
    a read-only home must not stop a command."""
    if jax.config.jax_compilation_cache_dir:  # the user's own setting wins
        return Path(jax.config.jax_compilation_cache_dir)
    path = cache_dir()
    if path is None:
        return None
    try:
        import filelock  # noqa: F401  (JAX's lock for a shared cache; a dependency of fricjax)

        path.mkdir(parents=True, exist_ok=True)
    except (ImportError, OSError):
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_compilation_cache_max_size", MAX_SIZE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    return path
