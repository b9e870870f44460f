"""Every command as a user meets it: one line and a documented exit code for every failure,
checks before any work, nothing invented, nothing lost, and files that every command accepts.

The mechanism under test is :func:`fricjax.app.cli.main` (the one handler of every subcommand) with
the parse-time checks of :mod:`fricjax.app.cliargs` and the I/O helpers of :mod:`fricjax.io`.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fricjax.identify.log import load_log

import fricjax.app.demo as demo_mod
import fricjax.app.identify_cli as identify_cli
import fricjax.app.sweep_cli as sweep_cli
import fricjax.app.synthesize_cli as synthesize_mod
import fricjax.app.tune_cli as tune_cli
from fricjax.app.cli import EXIT_CODES, main
from fricjax.errors import (
    DataError,
    NoAnswerError,
    ParameterError,
    SolverError,
    message,
    plain,
)

#: ``fricjax tune`` by the trust region alone (its checkpoint; a few iterations, not a time budget)
TR = ["tune", "--method", "trust-region"]


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _sine(n=2000, dt=1e-3):
    t = dt * np.arange(n)
    q = 0.5 * np.sin(2 * np.pi * t)
    tau = 0.01 * np.gradient(np.gradient(q, dt), dt) + 0.05 * np.sign(np.gradient(q, dt))
    return t, q, tau


def _csv(path, t, q, tau):
    rows = "\n".join(f"{a:.17g},{b:.17g},{c:.17g}" for a, b, c in zip(t, q, tau))
    path.write_text("t,q,tau\n" + rows + "\n")
    return path


# ------------------------------------------------------------ the handler and its exit codes


@pytest.mark.parametrize(
    "exc, code, pattern",
    [
        (
            ParameterError(message("inertia", "a value > 0", np.float64(-4.0), "fix it")),
            2,
            r"error: inertia: expected a value > 0, got -4.0; fix it$",
        ),
        (NoAnswerError("no verified certificate; raise gamma"), 3, "no verified certificate"),
        (SolverError("start outside the feasible set"), 2, "feasible set"),
        (
            IsADirectoryError(21, "Is a directory", "some/dir"),
            2,
            r"some/dir: Is a directory; pass a file, not a folder",
        ),
        (PermissionError(13, "Permission denied", "ro/x.json"), 2, r"ro/x.json: Permission denied"),
        (NotADirectoryError(20, "Not a directory", "f/x"), 2, r"f/x: Not a directory; .*folder"),
        (FileNotFoundError(2, "No such file or directory", "gone.json"), 2, "gone.json"),
        (
            RuntimeError("boom\nsecond line"),
            1,
            r"internal error \(RuntimeError: boom second",
        ),
        (KeyboardInterrupt(), 130, r"fricjax synthesize: interrupted$"),
    ],
)
def test_every_failure_is_one_line_with_its_exit_code(monkeypatch, capsys, exc, code, pattern):
    import re

    def run(args):
        raise exc

    monkeypatch.setattr(synthesize_mod, "run", run)
    assert main(["synthesize"]) == code
    line = _one_line(capsys.readouterr().err)
    assert re.search(pattern, line), line
    # --debug, before or after the subcommand, adds the traceback
    for argv in (["--debug", "synthesize"], ["synthesize", "--debug"]):
        assert main(argv) == code
        err = capsys.readouterr().err
        assert "Traceback" in err and re.search(pattern, err.strip().splitlines()[-1])


def test_exit_codes_are_documented():
    from fricjax.app._docs import DOC_PATH

    text = DOC_PATH.read_text()
    codes = [c for c, _ in EXIT_CODES]
    assert codes == ["0", "2", "3", "130", "1"]
    for c, meaning in EXIT_CODES:
        assert f"| {c} | {meaning} |" in text
    assert "mkdir -p" in text  # the --out folder policy


def test_plain_numbers_in_messages():
    import jax.numpy as jnp

    assert message("a", "b", np.float64(4.0), "c") == "a: expected b, got 4.0; c"
    assert plain([np.float64(0.1), np.int64(2)]) == "[0.1, 2]"
    assert plain(jnp.asarray(1.5)) == "1.5"
    assert plain(np.arange(20.0)) == "array of shape (20,)"
    assert plain("abc") == "'abc'"
    assert "np." not in message("x", "y", {"k": np.float32(2.0)}, "z")
    assert "\n" not in message("x", "y", "a\nb", "z\nw")


# ------------------------------------------------------------ cheap checks before any work

BAD_FLAGS = [
    (["identify", "LOG", "--sigma0", "-1"], r"--sigma0: expected a number > 0 .*got -1.0"),
    (["identify", "LOG", "--sigma0", "1e300"], r"--sigma0: expected a finite .*got 1e\+300"),
    (["identify", "LOG", "--nodes", "0.1,0.1"], r"--nodes: .*strictly increasing.*'0.1,0.1'"),
    (["identify", "LOG", "--nodes", "0,nan"], r"--nodes: "),
    (["identify", "LOG", "--resonance", "0"], r"--resonance: expected a number > 0 .*got 0.0"),
    (["identify", "LOG", "--cutoff", "-5"], r"--cutoff: "),
    (["identify", "LOG", "--bias", "nan"], r"--bias: expected a finite number .*got nan"),
    (["identify", "LOG", "--bias", "inf"], r"--bias: "),
    (["identify", "LOG", "--out", "DIR"], r"--out: expected a file name"),
    (["identify", "LOG", "--out", "FILE/x.json"], r"--out: .*is a file, not a folder"),
    (["identify", "LOG", "--plots", "FILE"], r"--plots|--out"),
    (["identify", "DIR"], r"argument log: expected a file, got '.* \(a folder\)'"),
    (["identify", "MISSING"], r"argument log: expected an existing file"),
    (["identify", "LOG", "--segments", "3:1"], r"--segments: expected t0:t1 pairs"),
    (["synthesize", "DIR"], r"argument params: expected a file"),
    (["synthesize", "--gamma", "0"], r"--gamma: expected a number > 0"),
    (["synthesize", "--max-pole", "-1"], r"--max-pole: "),
    (["synthesize", "--control-weight", "-1"], r"--control-weight: "),
    (["synthesize", "--out", "DIR"], r"--out: expected a file name"),
    (["tune", "DIR"], r"argument params: expected a file"),
    (["tune", "--steps", "-1"], r"--steps: expected an integer >= 0, got -1"),
    (["tune", "--plants", "0"], r"--plants: "),
    (["tune", "--starts", "1.5"], r"--starts: expected an integer"),
    (["tune", "--radius", "nan"], r"--radius: "),
    (["tune", "--gamma", "-1"], r"--gamma: "),
    (["tune", "--dsigma0", "-1"], r"--dsigma0: "),
    (["tune", "--duration", "0"], r"--duration: "),
    (["tune", "--out", "FILE/t.json"], r"--out: "),
    ([*TR, "--resume", "--out", "NEWDIR/t.json"], r"--checkpoint: expected an existing file"),
    (["sweep", "DIR", "--samples", "2"], r"argument CONTROLLER.json: expected a file"),
    (["sweep", "CTRL", "--samples", "0"], r"--samples: expected an integer >= 1"),
    (["sweep", "CTRL", "--samples", "2", "--out", "FILE"], r"--out: expected a folder"),
    (["sweep", "CTRL", "--samples", "2", "--chunk", "0"], r"--chunk: "),
    (["sweep", "CTRL", "--samples", "2", "--spec", "DIR"], r"--spec: expected a file"),
    (["sweep", "CTRL"], r"required: --samples"),
    (["identify", "LOG", "--gaps", "fill"], r"--gaps: invalid choice"),
    (["demo", "--out", "FILE"], r"--out: expected a folder"),
    (["nonsense"], r"invalid choice: 'nonsense'"),
]


@pytest.mark.parametrize("argv, pattern", BAD_FLAGS, ids=[" ".join(a) for a, _ in BAD_FLAGS])
def test_bad_values_refused_before_any_work(tmp_path, monkeypatch, capsys, argv, pattern):
    """Exit 2, one line naming the flag, the value and the fix, and the work never started."""
    import re

    t, q, tau = _sine(200)
    names = {
        "LOG": str(_csv(tmp_path / "log.csv", t, q, tau)),
        "DIR": str(tmp_path),
        "FILE": str(tmp_path / "log.csv"),
        "MISSING": str(tmp_path / "missing.csv"),
        "CTRL": str(tmp_path / "c.json"),
        "NEWDIR": str(tmp_path / "new"),
    }
    (tmp_path / "c.json").write_text('{"controller": {"kind": "pd", "kp": 3.6, "kd": 0.21}}')
    before = sorted(os.listdir(tmp_path))

    def started(args):
        raise AssertionError("the work started before the arguments were checked")

    for mod in (identify_cli, synthesize_mod, tune_cli, sweep_cli, demo_mod):
        monkeypatch.setattr(mod, "run", started)
    if argv[0] == "tune" and "--resume" in argv:
        monkeypatch.undo()  # that check runs first thing in run(), before any build
        monkeypatch.setattr("fricjax.app.tune_cli.build_problem", started)

    def sub(a):  # "FILE/x.json" -> "<tmp>/log.csv/x.json"
        head, sep, tail = a.partition("/")
        return names[head] + sep + tail if head in names else a

    assert main([sub(a) for a in argv]) == 2
    line = _one_line(capsys.readouterr().err)
    assert re.search(pattern, line), line
    assert "; " in line  # ... and the fix
    assert sorted(os.listdir(tmp_path)) == before  # nothing written


# ------------------------------------------------------------ outputs


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_outputs_get_the_users_umask(tmp_path, umask):
    from fricjax.io import write_json_atomic

    old = os.umask(umask)
    try:
        p = write_json_atomic(tmp_path / "x.json", {"a": 1})
    finally:
        os.umask(old)
    assert (p.stat().st_mode & 0o777) == 0o666 & ~umask
    assert os.listdir(tmp_path) == ["x.json"]  # no temporary left


def test_out_creates_missing_folders_but_refuses_files_and_folders(tmp_path):
    from fricjax.io import check_output_dir, check_output_file, write_json_atomic

    deep = tmp_path / "a" / "b" / "c.json"
    check_output_file(deep)
    assert not (tmp_path / "a").exists()  # the check creates nothing
    write_json_atomic(deep, [1])
    assert json.loads(deep.read_text()) == [1]
    (tmp_path / "f").write_text("x")
    with pytest.raises(DataError, match="is a file, not a folder"):
        check_output_file(tmp_path / "f" / "x" / "c.json")
    with pytest.raises(DataError, match="a folder"):
        check_output_file(tmp_path / "a")
    with pytest.raises(DataError, match="expected a folder"):
        check_output_dir(tmp_path / "f")
    check_output_dir(tmp_path / "new" / "sweep")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_in_a_read_only_folder(tmp_path):
    from fricjax.io import check_output_file

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(DataError, match="writable folder"):
            check_output_file(ro / "x.json")
    finally:
        ro.chmod(0o755)


def test_write_failure_leaves_no_partial_file(tmp_path):
    from fricjax.io import write_atomic

    def write(tmp):
        with open(tmp, "w") as f:
            f.write("half")
        raise OSError(28, "No space left on device", tmp)

    with pytest.raises(OSError):
        write_atomic(tmp_path / "x.json", write)
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------ JSON inputs


def _params(tmp_path, edit):
    d = {
        "format": "fricjax.params/1",
        "inertia": 0.01,
        "bias": 0.0,
        "sigma0": 1e4,
        "stribeck": {
            "fc_pos": 0.05,
            "fc_neg": 0.05,
            "fs_pos": 0.08,
            "fs_neg": 0.08,
            "vs": 0.01,
            "delta": 2.0,
            "fv": 0.01,
        },
        "fuzzy": {"nodes": [-0.1, 0.0, 0.1], "alpha": [-2e4, 0.0, -2e4], "sigma0": 1e4, "d0": 0.01},
    }
    edit(d)
    p = tmp_path / "p.json"
    p.write_text(json.dumps(d))
    return p


def _set(path, value):
    def edit(d):
        *head, last = path
        for k in head:
            d = d[k]
        if value is KeyError:
            del d[last]
        else:
            d[last] = value

    return edit


@pytest.mark.parametrize("command", ["synthesize", "tune"])
@pytest.mark.parametrize(
    "edit, pattern",
    [
        (_set(["inertia"], "abc"), r"PARAMS.inertia: expected a number, got 'abc'"),
        (_set(["inertia"], [1, 2]), r"PARAMS.inertia: expected a number"),
        (_set(["inertia"], 1e300), r"PARAMS.inertia: expected a finite number"),
        (_set(["fuzzy", "alpha"], KeyError), r"PARAMS.fuzzy.alpha: expected"),
        (_set(["fuzzy", "nodes"], [0.1, 0.1, 0.2]), r"PARAMS.fuzzy.nodes"),
        (_set(["fuzzy", "d0"], "x"), r"PARAMS.*d0.*'x'"),
    ],
)
def test_bad_params_files_one_line(tmp_path, capsys, monkeypatch, command, edit, pattern):
    import re

    monkeypatch.setattr("fricjax.app.tune_cli.run_batch", None)  # never reached
    p = _params(tmp_path, edit)
    argv = [command, str(p), "--out", str(tmp_path / "o.json")]
    assert main(argv + (["--no-progress"] if command == "tune" else [])) == 2
    line = _one_line(capsys.readouterr().err)
    assert re.search(pattern, line), line
    assert not (tmp_path / "o.json").exists()


def test_json_nan_literal_and_binary_refused(tmp_path, capsys):
    p = tmp_path / "c.json"
    p.write_text('{"controller": {"kind": "pd", "kp": NaN, "kd": 0.2}}')
    assert main(["sweep", str(p), "--samples", "1", "--out", str(tmp_path / "s")]) == 2
    assert "CONTROLLER.json.controller.kp: expected a finite number" in _one_line(
        capsys.readouterr().err
    )
    p.write_bytes(b"\xff\xfe\x00garbage")
    assert main(["sweep", str(p), "--samples", "1", "--out", str(tmp_path / "s")]) == 2
    _one_line(capsys.readouterr().err)


def test_sweep_accepts_every_controller_kind():
    from fricjax.controllers import DOBGains, PDGains, gains_to_dict, table2_proposed
    from fricjax.controllers.presets import table2_dob

    for g in (PDGains(3.0, 0.2), table2_dob(), table2_proposed()):
        d = {"controller": gains_to_dict(g)}
        got = sweep_cli.controllers_from_json(d)
        kind = d["controller"]["kind"]
        ctrl, gains = got[kind]
        assert type(gains) is type(g)
        assert {"pd", "dob"} <= set(got)
        if isinstance(g, (PDGains, DOBGains)):
            np.testing.assert_allclose(gains_to_dict(gains)["kp"], gains_to_dict(g)["kp"])
        else:  # the proposed gains come back whole: K, the observer's l_i and the fuzzy model
            np.testing.assert_allclose(gains.k_z, g.k_z)
            np.testing.assert_allclose(gains.l, g.l)
            np.testing.assert_allclose(gains.fuzzy.alpha, g.fuzzy.alpha)


def test_tune_reads_the_identified_fuzzy_model(tmp_path):
    from fricjax.app.user_joint import load_joint

    """The controller runs the file's nodes and alpha_i, not a model rebuilt from the map."""
    p = _params(tmp_path, lambda d: None)
    joint, fuzzy = load_joint(str(p))
    np.testing.assert_array_equal(np.asarray(fuzzy.nodes), [-0.1, 0.0, 0.1])
    np.testing.assert_array_equal(np.asarray(fuzzy.alpha), [-2e4, 0.0, -2e4])
    assert float(fuzzy.d0) == 0.01 and float(joint.inertia) == 0.01


# ------------------------------------------------------------ logs: nothing invented


def test_time_gap_refused_or_split_never_filled(tmp_path, capsys):
    t, q, tau = _sine(3000)
    t = t.copy()
    t[2000:] += 1.0  # the logger paused for 1 s
    with pytest.raises(DataError, match=r"jumps by 1.001 s .* row 2000 to row 2001") as e:
        load_log({"t": t, "q": q, "tau": tau})
    assert "--gaps longest" in str(e.value) and "\n" not in str(e.value)
    lg = load_log({"t": t, "q": q, "tau": tau}, gaps="longest")
    assert lg.info["samples"] == len(lg.t) == 2000  # real rows only
    np.testing.assert_array_equal(lg.t, t[:2000])
    assert [s["samples"] for s in lg.info["segments"]] == [2000, 1000]
    assert [s["used"] for s in lg.info["segments"]] == [True, False]
    # through the CLI: exit 2, one line, nothing written
    log = _csv(tmp_path / "gap.csv", t, q, tau)
    out = tmp_path / "p.json"
    assert main(["identify", str(log), "--out", str(out), "--no-progress"]) == 2
    assert "never filled" in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_jitter_resampled_but_samples_count_real_rows():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 2500))
    lg = load_log({"t": t, "q": np.sin(t), "tau": np.cos(t)})
    assert lg.info["resampled"] and lg.info["samples"] == 2500
    assert lg.info["grid_points"] == len(lg.t)


@pytest.mark.parametrize("col", ["q", "tau", "t"])
@pytest.mark.parametrize("value", [1e300, -1e300, 1e13])
def test_absurd_log_values_named(col, value):
    t, q, tau = _sine(500)
    d = {"t": t.copy(), "q": q.copy(), "tau": tau.copy()}
    if col == "t" and abs(value) < 1e15:
        value = 1e300  # epoch seconds are legal timestamps; 1e300 s is not
    d[col][123] = value
    with pytest.raises(DataError, match=rf"row 124, column '{col}' is "):
        load_log(d)


def test_a_spike_far_beyond_the_column_is_a_bad_row():
    t, q, tau = _sine(500)
    tau = tau.copy()
    tau[50] = 1e6 * np.percentile(np.abs(tau), 99) * 2
    with pytest.raises(DataError, match="row 51, column 'tau'"):
        load_log({"t": t, "q": q, "tau": tau})


# ------------------------------------------------------------ no answer: exit 3


def test_synthesize_without_certificate_exits_3(tmp_path, capsys):
    out = tmp_path / "c.json"
    assert main(["synthesize", "--model", "continuous", "--gamma", "1e-9", "--out", str(out)]) == 3
    captured = capsys.readouterr()
    assert "no verified certificate" in _one_line(captured.err)
    d = json.loads(out.read_text())
    assert d["controller"] is None and d["status"]
    # ... and sweep refuses that file in one line (exit 2: the file has no gains)
    assert main(["sweep", str(out), "--samples", "1", "--out", str(tmp_path / "s")]) == 2
    assert "controller" in _one_line(capsys.readouterr().err)


def test_synthesize_sampled_refuses_continuous_flags(tmp_path, capsys):
    """--gamma / --max-pole / --control-weight belong to --model continuous: refused, not
    silently ignored, before any work."""
    out = tmp_path / "c.json"
    assert main(["synthesize", "--gamma", "10", "--out", str(out)]) == 2
    assert "--gamma" in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_synthesize_observer_ff_belongs_to_the_dob(tmp_path, capsys):
    """--observer-ff sets the DOB's observer (docs/controllers.md); with another kind it is
    refused in one line, before any synthesis."""
    out = tmp_path / "c.json"
    argv = ["synthesize", "--kind", "proposed", "--observer-ff", "reference", "--out", str(out)]
    assert main(argv) == 2
    assert "--observer-ff" in _one_line(capsys.readouterr().err)
    assert not out.exists()


def _fake_tuner(monkeypatch, fail=None):
    """``fricjax tune``'s heavy parts replaced: run_batch writes its checkpoint, as the real
    one does after every iteration, then returns one result per joint (or raises ``fail``)."""
    from types import SimpleNamespace

    def run_batch(prob, checkpoint, resume, progress):
        Path(checkpoint).write_text("{}")
        if fail is not None:
            raise fail
        h = [{"feasible": True, "verified": True}]
        res = SimpleNamespace(
            history=h,
            rms_initial=2.0,
            rms_final=1.0,
            cost_initial=2.0,
            cost_final=1.0,
            n_sims=1,
            n_model_runs=0,
            n_lmi=1,
            seconds=0.0,
            stopped="steps",
        )
        return [res]

    monkeypatch.setattr(
        "fricjax.app.tune_cli.build_problem", lambda *a, **k: SimpleNamespace(certifier=None)
    )
    monkeypatch.setattr("fricjax.app.tune_cli.run_batch", run_batch)
    monkeypatch.setattr("fricjax.app.tune_cli.tuned_to_json", lambda res, prob: {"ok": 1})


def test_tune_removes_its_default_checkpoint_keeps_a_named_one(tmp_path, monkeypatch, capsys):
    _fake_tuner(monkeypatch)
    out = tmp_path / "t.json"
    assert main([*TR, "--out", str(out), "--no-progress"]) == 0
    assert out.exists() and not Path(f"{out}.ckpt.json").exists()
    ck = tmp_path / "keep.json"
    assert main([*TR, "--out", str(out), "--checkpoint", str(ck), "--no-progress"]) == 0
    assert ck.exists()


def test_tune_with_no_certified_start_exits_3(tmp_path, monkeypatch, capsys):
    _fake_tuner(monkeypatch, fail=SolverError("start: expected a certified start, got ..."))
    out = tmp_path / "t.json"
    assert main([*TR, "--out", str(out), "--no-progress"]) == 3
    assert "certified start" in _one_line(capsys.readouterr().err)
    assert not out.exists()


# ------------------------------------------------------------ interrupt


@pytest.mark.slow
def test_ctrl_c_exits_130_quickly(tmp_path):
    """Ctrl-C inside the computation (compiling or running the sweep) ends with 130 at once."""
    import threading

    ctrl = tmp_path / "c.json"
    ctrl.write_text('{"controller": {"kind": "pd", "kp": 3.6, "kd": 0.21}}')
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fricjax",
            "sweep",
            str(ctrl),
            "--samples",
            "256",
            "--out",
            str(out),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    err = []
    started = threading.Event()

    def read():  # the progress bar's first character: the sweep has begun
        err.append(proc.stderr.read(1))
        started.set()
        err.append(proc.stderr.read())

    threading.Thread(target=read, daemon=True).start()
    assert started.wait(180), "the sweep never started"
    time.sleep(1.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    waited = time.monotonic() - t0
    time.sleep(0.2)
    text = "".join(err)
    assert proc.returncode == 130, text
    assert "interrupted" in text and "Traceback" not in text
    assert waited < 10.0, waited  # the watchdog's grace is 2 s (plus a loaded machine)
    assert not (out / "summary.json").exists()


# ------------------------------------------------------------ round trip through the CLI


@pytest.mark.slow
def test_round_trip_identify_synthesize_tune_sweep(tmp_path, capsys):
    """Every file a command writes is accepted by every command that reads it."""
    import pandas as pd
    from fricjax.identify.synthetic import identification_experiment

    log, _ = identification_experiment(speeds=np.geomspace(0.005, 0.4, 4), hold=0.8)
    logf = tmp_path / "log.csv"
    pd.DataFrame(log).to_csv(logf, index=False)
    params = tmp_path / "run" / "params.json"  # a missing folder is created
    # the built-in joint is compliant: its first resonance (20 Hz) keeps the inertia fit below
    # it, as identify's warning asks (above it the fit sees the motor side alone)
    argv = ["identify", str(logf), "--out", str(params), "--no-progress", "--resonance", "20"]
    assert main(argv) == 0
    p = json.loads(params.read_text())
    assert p["source"]["samples"] == len(log["t"])
    assert (params.stat().st_mode & 0o777) == 0o666 & ~_umask()

    ctrl = tmp_path / "controller.json"
    # the defaults give an answer: the chatter bound is the one the drive identify read from the
    # log sets (its encoder step and effort noise on a loop of its bandwidth, plus what the
    # reference's feed-forward commands), no longer a fraction of a limit guessed from the log
    assert main(["synthesize", str(params), "--out", str(ctrl)]) == 0
    assert "status optimal" in capsys.readouterr().out
    c = json.loads(ctrl.read_text())
    np.testing.assert_allclose(c["controller"]["fuzzy"]["alpha"], p["fuzzy"]["alpha"])
    assert c["sampled"]["rho_max"] < 1  # (an infeasible request: tests/test_design_chain.py)

    tuned = tmp_path / "tuned.json"
    argv = [*TR, str(params), "--out", str(tuned), "--steps", "1", "--duration", "1.5"]
    assert main([*argv, "--no-progress"]) == 0
    assert not (tmp_path / "tuned.json.ckpt.json").exists()  # removed after success
    tj = json.loads(tuned.read_text())
    assert tj["controller"]["fuzzy"]["nodes"] == p["fuzzy"]["nodes"]
    np.testing.assert_allclose(tj["controller"]["fuzzy"]["alpha"], p["fuzzy"]["alpha"])

    for f in (ctrl, tuned):
        out = tmp_path / f"sweep_{f.stem}"
        assert main(["sweep", str(f), "--samples", "2", "--out", str(out), "--no-progress"]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert set(s["controllers"]) == {"pd", "dob", "proposed"}
    capsys.readouterr()


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m
