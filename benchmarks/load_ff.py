"""The load feed-forward on a MuJoCo gravity link (docs/controllers.md, "Load feed-forward"):
the figures quoted there, repeatable.

    python benchmarks/load_ff.py [--dir DIR] [--samples 32]

Makes the link of ``tests/test_load_ff.py`` (``tests/oracles.gravity_log``: m g l 3.2 N m,
J 0.15 kg m^2), runs ``fricjax identify``, ``fricjax synthesize --kind pd`` and ``--kind dob``
with the log's own drive (no delay; files kept in ``--dir``, reused when there), and prints the
held-out median / p95 RMS of each controller with its load feed-forward, without it, and with the
feed-forward at the reference instead of the measured position (a child process: the position
is read when the step is traced), plus a soft PD (``kp`` 30, ``kd`` 3) the same three ways.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _prepare(workdir: Path) -> None:
    """The log, params.json, pd.json and dob.json in ``workdir`` (made where missing)."""
    sys.path.insert(0, str(ROOT / "tests"))
    import oracles
    from test_load_ff import LINK

    from fricjax.app.cli import main

    log, params, drive = workdir / "g.npz", workdir / "p.json", workdir / "drive.json"
    if not log.exists():
        np.savez(log, **oracles.gravity_log(**LINK)[0])
    if not params.exists():
        assert main(["identify", str(log), "--out", str(params), "--no-progress"]) == 0
    drive.write_text('{"format": "fricjax.drive/1", "delay": 0}')
    for kind in ("pd", "dob"):
        out = workdir / f"{kind}.json"
        if not out.exists():
            args = ["synthesize", str(params), "--kind", kind, "--drive", str(drive)]
            assert main([*args, "--out", str(out)]) == 0


def _measure(path: Path, samples: int, at: str, soft: bool) -> None:
    """Print the held-out RMS of ``path``'s controller with and without its load feed-forward
    (``at``: ``measured`` or ``reference``; ``soft``: the PD with ``kp`` 30, ``kd`` 3)."""
    from fricjax.controllers import load_ff

    if at == "reference":
        load_ff.ff_position = lambda obs: obs.q_ref
    from fricjax.app.drive_cli import resolve_drive
    from fricjax.controllers import controller_for
    from fricjax.design.synthesize import controller_from_json
    from fricjax.params import joint_from_params
    from fricjax.sweep import identified_spec, run_sweep

    d = json.loads(path.read_text())
    plant = d["plant"]
    joint = joint_from_params(plant, resolve_drive(SimpleNamespace(drive=None), plant)[0])
    g = controller_from_json(d)
    if soft:
        g = g._replace(kp=30.0, kd=3.0)
    ctrls = {"ff": (controller_for(g), g), "none": (controller_for(g), load_ff.with_load(g, None))}
    spec = identified_spec(plant)
    res = run_sweep(ctrls, samples, spec, joint=joint, duration=10.0, progress=False)
    rms = np.asarray(res.metrics.rms)
    name = path.stem + (" (kp 30, kd 3)" if soft else "")
    for k, lab in enumerate(res.controllers):
        what = f"feed-forward at the {at} position" if lab == "ff" else "no load feed-forward"
        med, p95 = np.median(rms[:, k]), np.percentile(rms[:, k], 95)
        print(f"{name}, {what}: held-out RMS median {med:.4g} rad, p95 {p95:.4g} rad")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", default="load_ff_bench")
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)  # path at soft
    a = ap.parse_args()
    if a.child:
        _measure(Path(a.child[0]), a.samples, a.child[1], a.child[2] == "soft")
        return
    workdir = Path(a.dir)
    workdir.mkdir(parents=True, exist_ok=True)
    _prepare(workdir)
    pd, dob = workdir / "pd.json", workdir / "dob.json"
    runs = ((pd, False), (pd, True), (dob, False))
    for path, soft in runs:
        for at in ("measured", "reference"):
            child = [str(path), at, "soft" if soft else "-"]
            cmd = [sys.executable, __file__, "--samples", str(a.samples), "--child", *child]
            subprocess.run(cmd, check=True)


if __name__ == "__main__":
    main()
