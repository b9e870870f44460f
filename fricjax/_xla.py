"""XLA options that fricjax sets at import time (before JAX creates its CPU client).

Computation: edits ``os.environ["XLA_FLAGS"]`` only; XLA reads it once, when the first backend
starts, so this must run before any JAX computation (``import fricjax`` does it first thing).

* :data:`WHILE_LOOP_OPTION` raises XLA's CPU "small while loop" threshold so the closed-loop
  ``lax.scan`` of :func:`fricjax.simulate.simulate` compiles into one kernel (XLA's cost
  estimate counts the whole ``(n, 6)`` input and ``(n, 10)`` output arrays as traffic of every
  iteration, so at the default threshold the loop is not hoisted and every period runs ~285
  separate kernels). The option is a key of ``--xla_backend_extra_options`` (a map; it cannot be
  passed as ``jax.jit(compiler_options=...)``): a user's own extra options are kept and the key
  appended; a user's own value of the key wins.
* ``--xla_force_host_platform_device_count=N``: one CPU device per usable core, so
  :mod:`fricjax.batch` shards batches over every core (a hoisted loop runs on one thread).
  ``N`` = ``FRICJAX_HOST_DEVICES`` if set, else the cores in this process's affinity mask. A
  count the user set is kept.

* :func:`batch_compiler_options`: the ``compiler_options`` of fricjax's batched closed-loop
  programs (:func:`fricjax.batch.simulate_batch`, the sweep; both run 64 runs per device by
  default; not the tuner's objective, not measured there): LLVM may use 512-bit vectors
  (``xla_cpu_prefer_vector_width``; XLA's default 256 leaves half of an AVX-512 core's lanes
  idle). A vmapped scan's loop body works on ``(batch,)`` vectors, so this runs 8 float64
  runs per instruction instead of 4: 9 to 26 % less time per run at 64 to 256 runs per device,
  but 4 and 46 % more at 1024 on one device (benchmarks/bench_simulate.py,
  docs/performance.md), hence the 64-run chunks; results bit-identical (elementwise IEEE
  arithmetic, no reassociation). Harmless on a CPU without AVX-512 (LLVM caps it at the
  widest registers the CPU has) and on other backends. Per program, not in ``XLA_FLAGS``, so
  that no other computation (identification's reductions) changes its rounding. A value of
  the flag the user set in ``XLA_FLAGS`` wins.

``FRICJAX_XLA_FLAGS=0`` turns all of this off. If the backend had already started when fricjax
was imported, :func:`configure` warns once (:class:`XlaFlagsWarning`) naming the fix.
"""

from __future__ import annotations

import os
import sys
import warnings

#: XLA CPU option (bytes) above which a while loop is no longer compiled into one kernel.
WHILE_LOOP_KEY = "xla_cpu_small_while_loop_byte_threshold"
WHILE_LOOP_THRESHOLD = 1_000_000_000
WHILE_LOOP_OPTION = f"{WHILE_LOOP_KEY}={WHILE_LOOP_THRESHOLD}"
EXTRA = "--xla_backend_extra_options"
DEVICES = "--xla_force_host_platform_device_count"
#: XLA CPU option (bits): the vector width LLVM prefers in fricjax's batched programs.
VECTOR_WIDTH_KEY = "xla_cpu_prefer_vector_width"
VECTOR_WIDTH = 512


class XlaFlagsWarning(UserWarning):
    """fricjax's XLA options could not take effect (JAX's backend had already started)."""


_warned = False


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def host_device_count() -> int:
    """CPU devices fricjax asks for: ``FRICJAX_HOST_DEVICES`` or the usable cores."""
    v = os.environ.get("FRICJAX_HOST_DEVICES", "").strip()
    if v:
        try:
            n = int(v)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(
                f"FRICJAX_HOST_DEVICES: expected an integer >= 1, got {v!r}; unset it or pass "
                "e.g. FRICJAX_HOST_DEVICES=2"
            )
        return n
    return _cores()


def merged_flags(flags: str, n_devices: int | None) -> str:
    """``flags`` (an ``XLA_FLAGS`` string) with fricjax's options added where the user has not
    set them. Pure: returns the new string."""
    parts = flags.split()
    extra = [i for i, p in enumerate(parts) if p.startswith(EXTRA + "=")]
    if extra:
        i = extra[-1]  # XLA keeps the last occurrence
        value = parts[i].split("=", 1)[1]
        keys = {kv.split("=", 1)[0].strip() for kv in value.split(",") if kv.strip()}
        if WHILE_LOOP_KEY not in keys:
            parts[i] = f"{EXTRA}={value + ',' if value else ''}{WHILE_LOOP_OPTION}"
    else:
        parts.append(f"{EXTRA}={WHILE_LOOP_OPTION}")
    if n_devices is not None and not any(p.startswith(DEVICES + "=") for p in parts):
        parts.append(f"{DEVICES}={int(n_devices)}")
    return " ".join(parts)


def backend_started() -> bool:
    """Whether JAX has created a backend (checked without creating one)."""
    if "jax" not in sys.modules:
        return False
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - jax layout changed
        return False
    return bool(getattr(xla_bridge, "_backends", None))


def configure() -> None:
    """Add fricjax's XLA options to ``os.environ["XLA_FLAGS"]`` (see the module docstring)."""
    global _warned
    if _off():
        return
    old = os.environ.get("XLA_FLAGS", "")
    new = merged_flags(old, host_device_count())
    if new == old:
        return
    if backend_started():
        if not _warned:
            _warned = True
            warnings.warn(
                "fricjax: JAX's backend started before fricjax was imported, so its XLA "
                f"options ({new[len(old) :].strip()}) cannot take effect: every scan runs as "
                "many small kernels (several times slower) and batches use one core. Fix: "
                "import fricjax before running anything with JAX, or set XLA_FLAGS yourself "
                f"before starting Python (XLA_FLAGS='{new.strip()}').",
                XlaFlagsWarning,
                stacklevel=3,
            )
        return
    os.environ["XLA_FLAGS"] = new


def _off() -> bool:
    return os.environ.get("FRICJAX_XLA_FLAGS", "1").strip().lower() in ("0", "false", "no", "off")


def batch_compiler_options() -> dict:
    """``jax.jit(..., compiler_options=...)`` of a batched closed-loop program: ``{}`` when
    ``FRICJAX_XLA_FLAGS=0`` or the user set ``--xla_cpu_prefer_vector_width`` in
    ``XLA_FLAGS`` (theirs wins), else ``{"xla_cpu_prefer_vector_width": 512}`` (module
    docstring). Read when the program is defined (fricjax's modules: at import)."""
    if _off() or f"--{VECTOR_WIDTH_KEY}=" in os.environ.get("XLA_FLAGS", ""):
        return {}
    return {VECTOR_WIDTH_KEY: VECTOR_WIDTH}


def _is_console() -> bool:
    """Whether this process is the ``fricjax`` command (the console script or ``python -m
    fricjax``), not a program that imports fricjax."""
    import sys

    argv = list(getattr(sys, "orig_argv", []))
    if "-m" in argv[:-1] and argv[argv.index("-m") + 1] == "fricjax":
        return True
    return os.path.basename(sys.argv[0] if sys.argv else "") == "fricjax"


def exit_on_interrupt_while_starting() -> None:
    """For the ``fricjax`` command only: a Ctrl-C while it imports (JAX takes seconds) ends
    the process at once with exit code 130, before anything was written, instead of a
    ``KeyboardInterrupt`` traceback from inside an import. :func:`fricjax.app.cli.main`
    restores Python's own handler when it starts."""
    import signal
    import sys

    if not _is_console():
        return

    def handler(signum, frame):
        sys.stderr.write("fricjax: interrupted\n")
        sys.stderr.flush()
        os._exit(130)

    try:
        signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread
        pass
