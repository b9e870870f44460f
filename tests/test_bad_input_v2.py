"""Bad input, second round (issue 29): each defect a new user met, as a test that fails on it.

Every command runs in-process through :func:`fricjax.app.cli.main` (the one handler of every
subcommand): a failure is exit 2 (bad input) or 3 (no answer) with one line on stderr naming the
field, never exit 1 and never a traceback. The last test fuzzes log and JSON files with
hypothesis under the same rule.
"""

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from test_cli import _csv, _one_line, _params, _set, _sine

from fricjax.app.cli import main

PD = '{"controller": {"kind": "pd", "kp": 3.6, "kd": 0.21}}'


def _fails(capsys, argv, code=2, pattern=None) -> str:
    assert main(argv) == code
    line = _one_line(capsys.readouterr().err)
    if pattern is not None:
        assert re.search(pattern, line), line
    return line


# ------------------------------------------------------------ 1. sweep CONTROLLER.json


def test_sweep_controller_json_applies_drive_and_reference(tmp_path, capsys):
    """--drive and --reference reach the built-in joint: a 0.001 N m limit saturates every
    run, and a bad drive or reference file is refused as by `sweep PARAMS.json`."""
    c = tmp_path / "c.json"
    c.write_text(PD)
    drive = tmp_path / "d.json"
    drive.write_text('{"effort_limit": 0.001}')
    out = tmp_path / "s"
    argv = ["sweep", str(c), "--samples", "2", "--duration", "0.5", "--no-progress"]
    assert main([*argv, "--out", str(out), "--drive", str(drive)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controllers"]["pd"]["saturated_fraction"] == 1.0
    capsys.readouterr()
    drive.write_text('{"effort_limit": -3}')
    _fails(capsys, [*argv, "--out", str(tmp_path / "s2"), "--drive", str(drive)], 2, "effort_limit")
    ref = tmp_path / "r.bin"
    ref.write_bytes(bytes(range(256)) * 3)
    _fails(capsys, [*argv, "--out", str(tmp_path / "s3"), "--reference", str(ref)], 2, "r.bin")
    assert not (tmp_path / "s2").exists() or not any((tmp_path / "s2").iterdir())


# ------------------------------------------------------------ 3. replay never emits garbage


def _replay(monkeypatch, capsys, tmp_path, rows, *extra):
    import io

    c = tmp_path / "c.json"
    c.write_text(PD)
    monkeypatch.setattr(sys, "stdin", io.StringIO("".join(r + "\n" for r in rows)))
    code = main(["replay", str(c), *extra])
    cap = capsys.readouterr()
    return code, cap.out.split(), cap.err


GOOD = "0,0.001,0,0,0.1,0,0"


@pytest.mark.parametrize(
    "bad",
    [
        "0.001,0.001,nan,0,0.1,0,0",
        "0.001,0.001,inf,0,0.1,0,0",
        "0.001,0.001,1e308,0,0.1,0,0",
        "0.001,0,0,0,0.1,0,0",
        "0.001,-0.001,0,0,0.1,0,0",
    ],
)
@pytest.mark.parametrize("backend", ["jax", "c"])
def test_replay_bad_row_is_a_fault(monkeypatch, capsys, tmp_path, bad, backend):
    if backend == "c" and shutil.which("cc") is None:
        pytest.skip("no C compiler")  # reason: --backend c compiles the exported step
    b = ("--backend", backend)
    code, out, err = _replay(monkeypatch, capsys, tmp_path, [GOOD, bad, GOOD], *b)
    assert code == 2 and len(out) == 1
    assert "stdin line 2" in _one_line(err)
    code, out, err = _replay(
        monkeypatch, capsys, tmp_path, [GOOD, bad, GOOD], "--on-bad-row", "hold", *b
    )
    assert code == 0 and len(out) == 3
    tau = [float(x) for x in out]
    assert all(np.isfinite(tau)) and tau[1] == tau[0]
    # the state was not poisoned: the third row gives what it gives after the first alone
    _, clean, _ = _replay(monkeypatch, capsys, tmp_path, [GOOD, GOOD], *b)
    assert tau[2] == float(clean[1])
    assert "line 2" in err and "held the last effort" in err


def test_replay_dt_flag_checked_at_parse(monkeypatch, capsys, tmp_path):
    for dt in ("0", "-0.001", "nan"):
        code, _, err = _replay(monkeypatch, capsys, tmp_path, [GOOD], "--dt", dt)
        assert code == 2
        line = _one_line(err)
        assert "--dt" in line and "Hz" not in line, line
    c = tmp_path / "c.json"
    c.write_text(PD)
    _fails(capsys, ["export-c", str(c), "--dt", "0", "--out", str(tmp_path / "o")], 2, "--dt")


def _build_c(tmp_path):
    import shutil

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")  # reason: the exported C replay needs one to build
    from fricjax.controllers.presets import TABLE2_PD
    from fricjax.export_c import export_c

    export_c(TABLE2_PD, tmp_path / "c")
    exe = tmp_path / "c" / "replay"
    subprocess.run(
        ["cc", "-std=c99", "-O2", "-Wall", "-Werror", "-o", str(exe)]
        + [str(tmp_path / "c" / n) for n in ("replay.c", "fricjax_controller.c")]
        + ["-lm"],
        check=True,
    )
    return exe


def test_c_replay_bad_rows_and_long_lines(tmp_path):
    from fricjax.export_c import REPLAY_MAX_LINE

    exe = _build_c(tmp_path)
    long_ok = "0,0.001,0,0,0.1,0," + "0" * (REPLAY_MAX_LINE - 20)
    assert len(long_ok) <= REPLAY_MAX_LINE
    too_long = "0,0.001,0,0,0.1,0," + "0" * (REPLAY_MAX_LINE + 10)
    r = subprocess.run([str(exe)], input=f"{GOOD}\n{long_ok}\n", capture_output=True, text=True)
    assert r.returncode == 0 and len(r.stdout.split()) == 2
    for bad in ("0,0.001,nan,0,0.1,0,0", "0,0.001,1e308,0,0.1,0,0", "0,0,0,0,0.1,0,0", too_long):
        rows = f"{GOOD}\n\n{bad}\n{GOOD}\n"
        r = subprocess.run([str(exe)], input=rows, capture_output=True, text=True)
        assert r.returncode == 2 and "line 3" in r.stderr and len(r.stdout.split()) == 1, r
        r = subprocess.run(
            [str(exe), "--on-bad-row", "hold"], input=rows, capture_output=True, text=True
        )
        tau = [float(x) for x in r.stdout.split()]
        assert r.returncode == 0 and len(tau) == 3 and all(np.isfinite(tau)), r
        assert tau[1] == tau[0] and "line 3" in r.stderr
    # the line after a too-long one is counted right
    r = subprocess.run([str(exe)], input=f"{too_long}\nx\n", capture_output=True, text=True)
    assert "line 1" in r.stderr and "longer than" in r.stderr


# ------------------------------------------------------------ 4. Ctrl-C during tune


def test_interrupted_console_exits_130_without_teardown(tmp_path):
    """The console path ends an interrupted command with os._exit(130) (no runtime teardown)."""
    code = (
        "import sys, fricjax.app.cli as c\n"
        "def run(args): raise KeyboardInterrupt\n"
        "import fricjax.app.demo as d\n"
        "orig = d.register\n"
        "def reg(sub):\n"
        "    orig(sub); sub.choices['demo'].set_defaults(func=run)\n"
        "d.register = reg\n"
        "sys.argv = ['fricjax', 'demo']\n"
        "import atexit; atexit.register(lambda: print('TEARDOWN'))\n"
        "sys.exit(c.main())\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 130, r.stderr
    assert "interrupted" in r.stderr and "TEARDOWN" not in r.stdout


# ------------------------------------------------------------ 5. gaps in q_ref


def test_q_ref_gaps_are_reported_never_filled(tmp_path, capsys):
    t, q, tau = _sine(3000)
    qr = q.copy()
    log = tmp_path / "log.csv"
    cells = [
        f"{a},{b},{c},{'' if 500 <= i < 600 else d}"
        for i, (a, b, c, d) in enumerate(zip(t, q, tau, qr))
    ]
    log.write_text("t,q,tau,q_ref\n" + "\n".join(cells) + "\n")
    from fricjax.identify.log import load_log

    from fricjax.app.identify_cli import _add_drive_and_reference

    params = {}
    _add_drive_and_reference(params, load_log(log), log)
    assert "reference" not in params
    assert any("q_ref" in w and "100 empty" in w for w in params["warnings"]), params


# ------------------------------------------------------------ 6. exit 1 on bad input


@pytest.mark.parametrize("n", [51, 75, 99])
def test_short_logs_are_bad_input(tmp_path, capsys, n):
    t, q, tau = _sine(n)
    log = _csv(tmp_path / "l.csv", t, q, tau)
    assert main(["identify", str(log), "--out", str(tmp_path / "p.json")]) in (2, 3)
    # the progress bar erases itself (\r) before the message: one line on a terminal
    _one_line(capsys.readouterr().err.split("\r")[-1])


def test_deep_and_huge_json_are_bad_input(tmp_path, capsys):
    p = tmp_path / "c.json"
    for text in (
        "[" * 100_000 + "]" * 100_000,
        '{"controller": {"kind": "pd", "kp": ' + "9" * 5000 + ', "kd": 0.2}}',
        '{"controller": {"kind": "pd", "kp": ' + "9" * 400 + ', "kd": 0.2}}',
        '{"a":' * 70 + "1" + "}" * 70,
    ):
        p.write_text(text)
        for argv in (["replay", str(p)], ["export-c", str(p), "--out", str(tmp_path / "o")]):
            _fails(capsys, argv, 2, r"CONTROLLER_OR_TUNED\.json")
        _fails(capsys, ["sweep", str(p), "--samples", "1", "--out", str(tmp_path / "s")], 2)


# ------------------------------------------------------------ 7. partial output


def test_export_c_all_or_none(tmp_path, capsys):
    c = tmp_path / "c.json"
    c.write_text(PD)
    out = tmp_path / "o"
    (out / "replay.c").mkdir(parents=True)
    line = _fails(capsys, ["export-c", str(c), "--out", str(out)], 2)
    assert ".tmp" not in line and "replay.c" in line
    assert sorted(p.name for p in out.iterdir()) == ["replay.c"]


def test_write_failure_names_the_users_path_and_leaves_nothing(tmp_path):
    from fricjax.io import write_all_atomic

    def full(tmp):
        raise OSError(28, "No space left on device")  # no file name, like a full disk

    def ok(tmp):
        open(tmp, "w").write("x")

    with pytest.raises(OSError) as err:
        write_all_atomic([(tmp_path / "a.txt", ok), (tmp_path / "b.txt", full)])
    assert err.value.filename == str(tmp_path / "b.txt")
    assert list(tmp_path.iterdir()) == []


def test_sweep_checks_its_outputs_before_computing(tmp_path, capsys, monkeypatch):
    import fricjax.sweep as sw

    monkeypatch.setattr(sw, "run_sweep", None)  # never reached
    c = tmp_path / "c.json"
    c.write_text(PD)
    out = tmp_path / "s"
    (out / "summary.json").mkdir(parents=True)
    _fails(capsys, ["sweep", str(c), "--samples", "1", "--out", str(out)], 2, "summary.json")
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]


def test_a_killed_writers_temp_file_is_removed(tmp_path):
    from fricjax.io import write_atomic

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = tmp_path / f".out.json.{dead}.abcd1234.tmp"
    stale.write_text("half")
    other = tmp_path / f".other.json.{dead}.abcd1234.tmp"
    other.write_text("half")
    write_atomic(tmp_path / "out.json", lambda tmp: open(tmp, "w").write("{}"))
    assert not stale.exists() and other.exists()  # only this output's leftovers


# ------------------------------------------------------------ 8. modes and symlinks


@pytest.mark.parametrize("umask", [0o022, 0o002])
def test_experiment_honours_the_umask(tmp_path, capsys, umask):
    old = os.umask(umask)
    try:
        assert main(["experiment", "--out", str(tmp_path / "e.csv"), "--speeds", "2"]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "e.csv").stat().st_mode & 0o777 == 0o666 & ~umask


def test_out_a_symlink_writes_through_to_its_target(tmp_path, capsys):
    target = tmp_path / "target.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    assert main(["experiment", "--out", str(link), "--speeds", "2"]) == 0
    assert link.is_symlink() and target.read_text().startswith("t,q_ref")


# ------------------------------------------------------------ 9. nonsense accepted


def _identify(tmp_path, capsys, log, *extra, pattern):
    _fails(capsys, ["identify", str(log), "--out", str(tmp_path / "p.json"), *extra], 2, pattern)
    assert not (tmp_path / "p.json").exists()


def test_time_in_ms_refused(tmp_path, capsys):
    t, q, tau = _sine()
    _identify(tmp_path, capsys, _csv(tmp_path / "l.csv", 1000 * t, q, tau), pattern="millisec")


@pytest.mark.parametrize("unit", ["rad", "m"])
def test_encoder_counts_refused(tmp_path, capsys, unit):
    t, q, tau = _sine()
    counts = np.round(q * 4096 / (2 * np.pi))
    extra = ["--position-unit", "m", "--effort-unit", "N"] if unit == "m" else []
    log = _csv(tmp_path / "l.csv", t, counts, tau)
    line = _fails(capsys, ["identify", str(log), "--out", str(tmp_path / "p.json"), *extra], 2)
    assert "encoder counts" in line and "degrees" not in line, line


def test_npz_defects_named(tmp_path, capsys):
    t, q, tau = _sine()
    p = tmp_path / "l.npz"
    np.savez(p, t=t, q=q + 0.1j, tau=tau)
    _identify(tmp_path, capsys, p, pattern=r"'q' has dtype complex")
    np.savez(p, t=t, q=np.stack([q, q], 1), tau=tau)
    _identify(tmp_path, capsys, p, pattern=r"'q' has shape \(2000, 2\)")
    _csv(p, t, q, tau)  # a CSV named .npz
    line = _fails(capsys, ["identify", str(p), "--out", str(tmp_path / "p.json")], 2)
    assert "not an NPZ" in line and "pickle" not in line


def test_duplicated_header_and_unknown_columns_field(tmp_path, capsys):
    t, q, tau = _sine()
    log = tmp_path / "l.csv"
    log.write_text("t,q,tau,tau\n" + "\n".join(f"{a},{b},{c},0" for a, b, c in zip(t, q, tau)))
    _identify(tmp_path, capsys, log, pattern="'tau' appears twice")
    log = _csv(tmp_path / "m.csv", t, q, tau)
    _identify(tmp_path, capsys, log, "--columns", "torque=tau", pattern="--columns.*'torque'")


@pytest.mark.parametrize("field", ["fc_pos", "fs_neg", "vs"])
def test_negative_friction_level_in_params(tmp_path, capsys, field):
    p = _params(tmp_path, _set(["stribeck", field], -0.05))
    for cmd in ("synthesize", "sweep"):
        out = tmp_path / ("o.json" if cmd == "synthesize" else "s")
        argv = [cmd, str(p), "--out", str(out)] + (["--samples", "1"] if cmd == "sweep" else [])
        _fails(capsys, argv, 2, rf"(PARAMS|CONTROLLER\.json)\.stribeck\.{field}: expected a number")


# ------------------------------------------------------------ 10. misleading messages


def test_messages_say_what_happened(tmp_path, capsys):
    c = tmp_path / "c.json"
    c.write_text(PD)
    line = _fails(capsys, ["sweep", str(c), "--samples", "1", "--out", "/proc/x"], 2)
    assert "No such file" not in line
    c.write_text('{"controller": {"kind": "pd", "kp": NaN, "kd": 0.2}}')
    _fails(capsys, ["replay", str(c)], 2, r"^fricjax replay: error: CONTROLLER_OR_TUNED\.json\.")


# ------------------------------------------------------------ 11. log size


def test_log_row_limit(tmp_path, capsys, monkeypatch):
    import fricjax.io as fio

    monkeypatch.setattr(fio, "MAX_ROWS", 1000)
    t, q, tau = _sine(1500)
    _identify(tmp_path, capsys, _csv(tmp_path / "l.csv", t, q, tau), pattern="more than the 1000")
    np.savez(tmp_path / "l.npz", t=t, q=q, tau=tau)
    _identify(tmp_path, capsys, tmp_path / "l.npz", pattern="more than the 1000")


def test_csv_reads_only_the_columns_used(tmp_path):
    from fricjax.identify.log import load_log

    t, q, tau = _sine()
    log = tmp_path / "l.csv"
    rows = (f"{a},{b},{c},junk" for a, b, c in zip(t, q, tau))
    log.write_text("t,q,tau,note\n" + "\n".join(rows) + "\n")
    got = load_log(log)
    assert got.info["samples"] == 2000


# ------------------------------------------------------------ the fuzz test


def _fuzz_outcome(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as e:  # pragma: no cover - main never raises it
        code = e.code
    err = capsys.readouterr().err
    assert code in (0, 2, 3), (code, err)
    if code:
        lines = [x for x in err.replace("\r", "\n").splitlines() if "error:" in x]
        assert len(lines) == 1 and "Traceback" not in err, err


@pytest.mark.slow
def test_fuzz_logs_and_json_files(tmp_path_factory, capsys):
    """Random log files (cells, headers, sizes) and JSON files (params, controller) through
    identify, replay and synthesize: exit 0, 2 or 3 with one error line, never 1."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    cell = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(-(10**30), 10**30).map(str),
        st.sampled_from(["", "nan", "abc", "1e400", '"x"', " ", "0x10"]),
    )
    header = st.lists(
        st.sampled_from(["t", "q", "tau", "qd", "q_ref", "x", ""]), min_size=1, max_size=5
    )

    @settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
    @given(
        header=header,
        rows=st.lists(st.lists(cell, min_size=1, max_size=5), max_size=60),
        sine=st.sampled_from([0, 0, 3, 60, 150]),
    )
    def logs(header, rows, sine):
        d = tmp_path_factory.mktemp("fz")
        lines = [",".join(header)] + [",".join(r) for r in rows]
        if sine:  # a plausible log with the random rows spliced in
            t, q, tau = _sine(sine)
            lines = ["t,q,tau"] + [f"{a},{b},{c}" for a, b, c in zip(t, q, tau)] + lines[1:]
        (d / "l.csv").write_text("\n".join(lines) + "\n")
        _fuzz_outcome(capsys, ["identify", str(d / "l.csv"), "--out", str(d / "p.json")])

    logs()

    leaf = st.one_of(
        st.none(), st.booleans(), st.integers(-(10**40), 10**40), st.floats(), st.text(max_size=5)
    )
    tree = st.recursive(
        leaf,
        lambda c: st.one_of(
            st.lists(c, max_size=4), st.dictionaries(st.text(max_size=4), c, max_size=4)
        ),
        max_leaves=12,
    )

    @settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
    @given(
        field=st.sampled_from(["inertia", "sigma0", "stribeck", "fuzzy", "controller", "kp"]),
        value=tree,
        base=st.sampled_from(["params", "controller"]),
    )
    def jsons(field, value, base):
        d = tmp_path_factory.mktemp("fj")
        if base == "params":
            p = _params(d, lambda x: x.__setitem__(field, value))
        else:
            obj = json.loads(PD)
            obj["controller"][field] = value
            p = d / "c.json"
            p.write_text(json.dumps(obj))
        import io

        sys.stdin = io.StringIO(GOOD + "\n")
        try:
            _fuzz_outcome(capsys, ["replay", str(p)])
        finally:
            sys.stdin = sys.__stdin__
        _fuzz_outcome(capsys, ["export-c", str(p), "--out", str(d / "c")])

    jsons()
