"""Multi-host recipe for ``fricjax.sweep.run_sweep`` (docs/sweep.md), runnable on one machine.

Start one process per host (here: per local process) with the same arguments except
``--process-id``::

    python benchmarks/multihost_sweep.py --coordinator 127.0.0.1:12355 --num-processes 2 \
        --process-id 0 --samples 8 --out sweep_mh.npz &
    python benchmarks/multihost_sweep.py --coordinator 127.0.0.1:12355 --num-processes 2 \
        --process-id 1 --samples 8 --out sweep_mh.npz

Each process calls ``jax.distributed.initialize``, evaluates its contiguous block of the sample
indices on its own devices (``jax.local_devices()``), and ``run_sweep`` all-gathers the blocks,
so every process returns the full result; process 0 writes it. Samples are keyed by their global
index, so the result equals a single-process sweep with the same seed.
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--coordinator", required=True, help="host:port of process 0")
    p.add_argument("--num-processes", type=int, required=True)
    p.add_argument("--process-id", type=int, required=True)
    p.add_argument("--samples", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=10.0, help="paper reference length [s]")
    p.add_argument("--chunk", type=int, default=None)
    p.add_argument("--out", required=True, help=".npz written by process 0")
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    jax.distributed.initialize(
        coordinator_address=args.coordinator,
        num_processes=args.num_processes,
        process_id=args.process_id,
    )
    import numpy as np

    from fricjax.controllers import TABLE2_PD, pd
    from fricjax.io import write_atomic
    from fricjax.sweep import run_sweep

    result = run_sweep(
        {"pd": (pd(), TABLE2_PD)},
        args.samples,
        seed=args.seed,
        duration=args.duration,
        chunk=args.chunk,
        progress=False,
    )
    if jax.process_index() == 0:

        def write(tmp):
            with open(tmp, "wb") as f:
                np.savez(
                    f,
                    params=result.params,
                    **{k: np.asarray(v) for k, v in result.metrics._asdict().items()},
                )

        write_atomic(args.out, write)
        print(
            f"process 0 of {jax.process_count()}: {len(result.params)} samples -> {args.out}",
            file=sys.stderr,
        )
    jax.distributed.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
