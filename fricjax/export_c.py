"""``fricjax export-c CONTROLLER_OR_TUNED.json --out DIR``: the controller's step as C99.

Writes three dependency-free files (only ``<math.h>``; double precision, a fixed-size state
struct, no allocation, no globals written):

* ``fricjax_controller.h``: ``fricjax_observation`` (``t, dt, q, qd, q_ref, qd_ref, qdd_ref``),
  ``fricjax_controller_state`` and the two functions ``fricjax_controller_init(state, obs0)`` and
  ``double fricjax_controller_step(state, obs)`` (the commanded effort);
* ``fricjax_controller.c``: the gains compiled in as exact hexadecimal constants, and the
  controller's ``init``/``step``, written operation for operation as :mod:`fricjax.controllers`
  computes them, so the C step equals the JAX step to rounding (``tests/test_export_c.py``
  checks every controller kind over whole trajectories);
* ``replay.c``: reads CSV rows ``t,dt,q,qd,q_ref,qd_ref,qdd_ref`` from stdin (one per period, no
  header), initializes on the first row, writes one commanded effort per line (``%.17g``), like
  ``fricjax replay``.

Build: ``cc -std=c99 -O2 -o replay replay.c fricjax_controller.c -lm`` (``-std=c99`` keeps the
compiler from contracting ``a*b + c`` into a fused multiply-add, which would change the last bits).

:class:`CRunner` compiles the same files into a shared library and calls the step from Python
through ``ctypes`` (the :class:`fricjax.runner.Runner` interface, about a microsecond a call).

Each controller kind is one function registered with :func:`c_kind` for its gains type: it
returns a :class:`CKind` (state fields, constants, init and step bodies). A new kind adds one such
function and nothing else.

Over 500 lines: most of it is the C text of the three controllers' steps, which must stay next
to the Python that writes it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from fricjax.errors import FricjaxTypeError, ParameterError, message


class CKind(NamedTuple):
    """The C of one controller kind.

    ``state``: member declarations of ``fricjax_controller_state`` (e.g. ``"double y[2];"``);
    ``constants``: ``(name, value or sequence of values)`` pairs, emitted as ``static const
    double``; ``init``: body of ``init(s, o)``; ``step``: body of ``step(s, o)`` that ends in
    ``return <effort>;``; ``helpers``: extra static C functions; ``kind``: its name.
    """

    kind: str
    state: tuple[str, ...]
    constants: tuple[tuple[str, object], ...]
    init: str
    step: str
    helpers: str = ""


#: gains type -> function(gains, options) -> CKind
_KINDS: dict[type, Callable[..., CKind]] = {}


def c_kind(gains_type: type):
    """Register the C emitter of a gains type: ``@c_kind(MyGains) def _(gains, **options)``
    (options: ``dob_order``, ``reading``; ignore what you do not use)."""

    def deco(fn):
        _KINDS[gains_type] = fn
        return fn

    return deco


def c_double(x: float) -> str:
    """An exact C99 literal of the scalar ``x`` (hexadecimal, in whatever unit ``x`` has),
    ``HUGE_VAL`` for infinities."""
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    return f"{x.hex()} /* {x!r} */" if x != 0 else ("-0.0" if math.copysign(1, x) < 0 else "0.0")


# --------------------------------------------------------------------------------------------
# The kinds

_PD_STEP = """\
    const double e = o->q - o->q_ref;
    return -KP * e - KD * (o->qd - o->qd_ref) + (FF_INERTIA * o->qdd_ref + FF_VISCOUS * o->qd_ref);
"""


def _register_builtin():
    from fricjax.controllers.dob_control import DOBGains
    from fricjax.controllers.fuzzy_observer import ProposedGains
    from fricjax.controllers.pd_control import PDGains

    @c_kind(PDGains)
    def _pd(g, **_):
        """``tau = -kp e - kd e_dot + J_n qdd_ref + f_v qd_ref`` (:func:`controllers.pd`)."""
        consts = (
            ("KP", g.kp),
            ("KD", g.kd),
            ("FF_INERTIA", g.ff_inertia),
            ("FF_VISCOUS", g.ff_viscous),
        )
        return CKind("pd", (), consts, "    (void)s;\n    (void)o;\n", "    (void)s;\n" + _PD_STEP)

    @c_kind(DOBGains)
    def _dob(g, *, dob_order=2, **_):
        """The DOB of :func:`fricjax.controllers.dob` with a Q-filter of ``dob_order``."""
        n = int(dob_order)
        wc = 2.0 * math.pi * float(g.cutoff)
        consts = (
            ("KP", g.kp),
            ("KD", g.kd),
            ("FV", g.fv),
            ("WC", wc),
            ("J_WC", float(g.inertia) * wc),
            ("FF_INERTIA", g.ff_inertia),
            ("FF_VISCOUS", g.ff_viscous),
            ("DELAY", g.delay),
        )
        state = (f"double y[{n}];", "double vlp;", "double tau1;", "double tau2;")
        init = f"""\
    int i;
    for (i = 0; i < {n}; ++i) s->y[i] = 0.0;
    s->vlp = o->qd;
    s->tau1 = 0.0;
    s->tau2 = 0.0;
"""
        step = f"""\
    int i;
    const double b = exp(-WC * o->dt);
    const double tau_used = DELAY > 0.5 ? s->tau2 : s->tau1;
    const double v = o->qd;
    const double d_hat = s->y[{n - 1}];
    const double x1 = (tau_used - FV * v) - J_WC * (v - s->vlp);
    const double e = o->q - o->q_ref;
    double tau;
    for (i = {n - 1}; i > 0; --i) s->y[i] = b * s->y[i] + (1.0 - b) * s->y[i - 1];
    s->y[0] = b * s->y[0] + (1.0 - b) * x1;
    s->vlp = b * s->vlp + (1.0 - b) * v;
    tau = (-KP * e - KD * (o->qd - o->qd_ref) + (FF_INERTIA * o->qdd_ref + FF_VISCOUS * o->qd_ref))
        + d_hat;
    s->tau2 = s->tau1;
    s->tau1 = tau;
    return tau;
"""
        return CKind(f"dob(order={n})", state, consts, init, step)

    @c_kind(ProposedGains)
    def _proposed(g, *, reading="consistent", **_):
        """The fuzzy observer of :func:`fricjax.controllers.proposed` (any nodes, triangular or
        Gaussian memberships, any reading)."""
        from fricjax.controllers.fuzzy_observer import READINGS
        from fricjax.fuzzy import Gaussian

        rd = READINGS[reading]
        fz = g.fuzzy
        nodes = np.asarray(fz.nodes, float)
        n = nodes.size
        consts = [
            ("K_P", g.k_p),
            ("K_D", g.k_d),
            ("S_Z_K_Z", rd.s_z * float(g.k_z)),
            ("LAM", g.lam),
            ("SIGMA0", fz.sigma0),
            ("D0", fz.d0),
            ("FF_INERTIA", g.ff_inertia),
            ("S_Z", rd.s_z),
            ("S_L", rd.s_l),
            ("S_K", rd.s_k),
            ("K_Z", g.k_z),
            ("ALPHA", np.asarray(fz.alpha, float)),
            ("L", np.asarray(g.l, float)),
            ("KAPPA", np.asarray(g.kappa, float)),
            ("KAPPA_PRIME", np.asarray(g.kappa_prime, float)),
        ]
        if n == 1:
            mu = "    mu[0] = 1.0;\n    (void)v;\n"
        elif isinstance(fz.membership, Gaussian):
            gaps = np.diff(nodes)
            spacing = np.concatenate([gaps[:1], (gaps[1:] + gaps[:-1]) / 2, gaps[-1:]])
            consts += [("NODES", nodes), ("WIDTH", float(fz.membership.width) * spacing)]
            mu = f"""\
    int i;
    double m = -HUGE_VAL, sum = 0.0;
    for (i = 0; i < {n}; ++i) {{
        const double r = (v - NODES[i]) / WIDTH[i];
        mu[i] = -0.5 * (r * r);
        if (mu[i] > m) m = mu[i];
    }}
    for (i = 0; i < {n}; ++i) {{
        mu[i] = exp(mu[i] - m);
        sum += mu[i];
    }}
    for (i = 0; i < {n}; ++i) mu[i] = mu[i] / sum;
"""
        else:
            left = np.concatenate([nodes[:1] - 1.0, nodes[:-1]])
            right = np.concatenate([nodes[1:], nodes[-1:] + 1.0])
            consts += [
                ("LEFT", left),
                ("RIGHT", right),
                ("RISE_DEN", nodes - left),
                ("FALL_DEN", right - nodes),
            ]
            mu = f"""\
    int i;
    for (i = 0; i < {n}; ++i) {{
        const double rise = i == 0 ? 1.0 : (v - LEFT[i]) / RISE_DEN[i];
        const double fall = i == {n - 1} ? 1.0 : (RIGHT[i] - v) / FALL_DEN[i];
        double x = rise < fall ? rise : fall;
        if (x < 0.0) x = 0.0;
        if (x > 1.0) x = 1.0;
        mu[i] = x;
    }}
"""
        helpers = f"""\
/* Normalized memberships mu_i(v) of the {n} nodes (fricjax.fuzzy.memberships). */
static void memberships(double v, double mu[{n}])
{{
{mu}}}

/* sum_i mu_i w_i */
static double blend(const double mu[{n}], const double w[{n}])
{{
    int i;
    double acc = 0.0;
    for (i = 0; i < {n}; ++i) acc += mu[i] * w[i];
    return acc;
}}

/* (exp(x) - 1) / x, series near 0 (fricjax.controllers.fuzzy_observer._signed_phi1) */
static double signed_phi1(double x)
{{
    if (fabs(x) < 1e-6) return 1.0 + x / 2.0 + x * x / 6.0;
    return expm1(x) / x;
}}
"""
        step = """\
    double mu[NODE_COUNT];
    const double e = o->q - o->q_ref;
    const double e_dot = o->qd - o->qd_ref;
    const double v = o->qd;
    const double z = s->z_hat;
    double alpha, l, kap, kapp, pd_part, tau_star, a, b, friction_hat, f_hat, tau;
    memberships(v, mu);
    alpha = blend(mu, ALPHA);
    l = blend(mu, L);
    kap = blend(mu, KAPPA);
    kapp = blend(mu, KAPPA_PRIME);
    pd_part = -(K_P * e + K_D * e_dot);
    tau_star = pd_part + S_Z_K_Z * z;
    a = alpha + S_L * l * S_Z * K_Z;
    b = S_K * kap * e + v + S_L * l * pd_part;
    friction_hat = SIGMA0 * z + D0 * v;
    f_hat = LAM * tau_star + S_K * kapp * e + friction_hat;
    tau = LAM * tau_star + f_hat;
    s->z_hat = z + (a * z + b) * o->dt * signed_phi1(a * o->dt);
    return tau + FF_INERTIA * o->qdd_ref;
"""
        init = "    (void)o;\n    s->z_hat = 0.0;\n"
        consts.insert(0, ("NODE_COUNT", n))
        return CKind(
            f"proposed(reading={reading!r}, nodes={n})",
            ("double z_hat;",),
            tuple(consts),
            init,
            step,
            helpers,
        )


_register_builtin()


# --------------------------------------------------------------------------------------------
# The files

_HEADER = """\
/* fricjax_controller.h: {kind}, generated by `fricjax export-c` (fricjax {version}).
 * C99, double precision, fixed-size state, no allocation. Units of the joint (rad, rad/s, N m;
 * m, m/s, N for a prismatic axis). Per control period, in this order (docs/deploy.md):
 * read the encoder, estimate the velocity, fill a fricjax_observation, call
 * fricjax_controller_step and send its result to the drive (which applies its delay, limit
 * and noise). Call fricjax_controller_init once, on the first observation.
 * Build: cc -std=c99 -O2 -c fricjax_controller.c
 */
#ifndef FRICJAX_CONTROLLER_H
#define FRICJAX_CONTROLLER_H

#define FRICJAX_CONTROLLER_KIND "{kind_c}"

typedef struct {{
    double t;       /* time [s] */
    double dt;      /* control period [s] */
    double q;       /* measured position [rad] */
    double qd;      /* estimated velocity [rad/s] */
    double q_ref;   /* reference position [rad] */
    double qd_ref;  /* reference velocity [rad/s] */
    double qdd_ref; /* reference acceleration [rad/s^2] */
}} fricjax_observation;

typedef struct {{
{state}
}} fricjax_controller_state;

/* Initialize the state on the first observation. */
void fricjax_controller_init(fricjax_controller_state *s, const fricjax_observation *o);

/* One control period: update the state, return the commanded effort [N m]. */
double fricjax_controller_step(fricjax_controller_state *s, const fricjax_observation *o);

#endif
"""

_SOURCE = """\
/* fricjax_controller.c: {kind}, generated by `fricjax export-c` from {source}.
 * The gains are compiled in (exact hexadecimal doubles); every expression follows the JAX
 * controller of fricjax.controllers operation for operation.
 */
#include <math.h>

#include "fricjax_controller.h"

{constants}
{helpers}
void fricjax_controller_init(fricjax_controller_state *s, const fricjax_observation *o)
{{
{init}}}

double fricjax_controller_step(fricjax_controller_state *s, const fricjax_observation *o)
{{
{step}}}
"""

#: The longest row ``replay.c`` reads, in characters without the newline (docs/deploy.md); a
#: longer line is a bad row (its line number is right: the rest of it is skipped).
REPLAY_MAX_LINE = 4095

#: C: whether every double of a controller state is finite (replay.c and CRunner's row.c).
FINITE_STATE_C = """
/* The state is doubles (or one unused char): every double of it must be finite. */
static int finite_state(const fricjax_controller_state *s)
{
    size_t k;
    double d;
    for (k = 0; k + sizeof d <= sizeof *s; k += sizeof d) {
        memcpy(&d, (const char *)s + k, sizeof d);
        if (!isfinite(d)) return 0;
    }
    return 1;
}
"""

REPLAY_C = (
    """\
/* replay.c: rows t,dt,q,qd,q_ref,qd_ref,qdd_ref on stdin (CSV, one per period, no header),
 * one commanded effort per line on stdout; initializes on the first row (like fricjax replay).
 * A bad row (not 7 numbers, NaN/inf, dt <= 0, longer than REPLAY_MAX_LINE characters, or an
 * effort or state that would not be finite) is a fault: exit 2 naming the line, or with
 * --on-bad-row hold the last effort again (0 before the first), the state kept, a warning on
 * stderr. It never writes NaN or inf.
 * Usage: replay [--on-bad-row stop|hold] < rows.csv
 * Build: cc -std=c99 -O2 -o replay replay.c fricjax_controller.c -lm
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fricjax_controller.h"

#define REPLAY_MAX_LINE """
    + str(REPLAY_MAX_LINE)
    + r"""
#define STR2(x) #x
#define STR(x) STR2(x)

static const char *parse(char *line, double x[7])
{
    char *p = line, *end;
    int i;
    for (i = 0; i < 7; ++i) {
        x[i] = strtod(p, &end);
        if (end == p) return "not 7 numbers";
        p = end;
        while (*p == ' ' || *p == '\t') ++p;
        if (i < 6) {
            if (*p != ',') return "not 7 numbers";
            ++p;
        }
    }
    while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') ++p;
    if (*p != '\0') return "not 7 numbers";
    for (i = 0; i < 7; ++i)
        if (!isfinite(x[i])) return "a NaN or inf";
    if (!(x[1] > 0.0)) return "dt <= 0";
    return NULL;
}

"""
    + FINITE_STATE_C
    + r"""
static int blank(const char *p)
{
    while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') ++p;
    return *p == '\0';
}

int main(int argc, char **argv)
{
    static char line[REPLAY_MAX_LINE + 2];
    double x[7], tau, last = 0.0;
    long n = 0;
    int started = 0, hold = 0;
    fricjax_controller_state s, saved;
    fricjax_observation o;
    if (argc == 3 && strcmp(argv[1], "--on-bad-row") == 0
        && (strcmp(argv[2], "stop") == 0 || strcmp(argv[2], "hold") == 0)) {
        hold = argv[2][0] == 'h';
    } else if (argc != 1) {
        fprintf(stderr, "replay: usage: replay [--on-bad-row stop|hold] < rows.csv\n");
        return 2;
    }
    memset(&s, 0, sizeof s);
    setvbuf(stdout, NULL, _IOLBF, 0);
    while (fgets(line, sizeof line, stdin)) {
        const char *why = NULL;
        size_t len = strlen(line);
        ++n;
        if (len > REPLAY_MAX_LINE && line[len - 1] != '\n') {
            int c;
            while ((c = getchar()) != EOF && c != '\n') {
            }
            why = "longer than " STR(REPLAY_MAX_LINE) " characters (the limit of replay.c)";
        } else if (blank(line)) {
            continue;
        } else {
            why = parse(line, x);
        }
        if (why == NULL) {
            int was = started;
            o.t = x[0]; o.dt = x[1]; o.q = x[2]; o.qd = x[3];
            o.q_ref = x[4]; o.qd_ref = x[5]; o.qdd_ref = x[6];
            saved = s;
            if (!started) {
                fricjax_controller_init(&s, &o);
                started = 1;
            }
            tau = fricjax_controller_step(&s, &o);
            if (!isfinite(tau) || !finite_state(&s)) {
                s = saved;
                started = was;
                why = "the effort or state would not be finite: values too large";
            }
        }
        if (why != NULL) {
            fprintf(stderr, "replay: line %ld: %s; expected 7 finite numbers "
                            "t,dt,q,qd,q_ref,qd_ref,qdd_ref with dt > 0; write one row per "
                            "period, no header%s\n", n, why,
                    hold ? " (held the last effort)" : "");
            if (!hold) return 2;
            tau = last;
        }
        last = tau;
        printf("%.17g\n", tau);
    }
    return 0;
}
"""
)


def _constants(consts) -> str:
    out = []
    for name, value in consts:
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            out.append(f"#define {name} {int(value)}")
            continue
        a = np.asarray(value, float)
        if a.ndim == 0:
            out.append(f"static const double {name} = {c_double(a)};")
        else:
            items = ",\n    ".join(c_double(x) for x in a)
            out.append(f"static const double {name}[{a.size}] = {{\n    {items},\n}};")
    return "\n".join(out) + "\n"


def controller_c(gains, *, dob_order: int = 2, reading: str = "consistent", source="gains"):
    """``{file name: text}`` of the three C files for ``gains``."""
    from fricjax import __version__
    from fricjax.controllers.validation import validate_gains

    validate_gains(gains)
    from fricjax.controllers.dob_control import dob
    from fricjax.controllers.fuzzy_observer import READINGS

    if reading not in READINGS:
        raise ParameterError(
            message("reading", f"one of {sorted(READINGS)}", reading, "use consistent")
        )
    dob(dob_order)  # checks the order
    fn = next((f for t, f in _KINDS.items() if isinstance(gains, t)), None)
    if fn is None:
        raise FricjaxTypeError(
            message(
                "gains",
                f"gains of a kind with a C emitter ({', '.join(t.__name__ for t in _KINDS)})",
                type(gains).__name__,
                "register one with fricjax.export_c.c_kind",
            )
        )
    k = fn(gains, dob_order=dob_order, reading=reading)
    state = "\n".join(f"    {d}" for d in (k.state or ("char unused; /* stateless */",)))
    return {
        "fricjax_controller.h": _HEADER.format(
            kind=k.kind, kind_c=k.kind.replace('"', "'"), version=__version__, state=state
        ),
        "fricjax_controller.c": _SOURCE.format(
            kind=k.kind,
            source=str(source).replace("*/", "* /"),
            constants=_constants(k.constants),
            helpers=k.helpers,
            init=k.init,
            step=k.step,
        ),
        "replay.c": REPLAY_C,
    }


def export_c(gains, out_dir, **options) -> list[Path]:
    """Write :func:`controller_c`'s files into ``out_dir`` (created), all or none
    (:func:`fricjax.io.write_all_atomic`); returns their paths."""
    from fricjax.io import write_all_atomic

    out = Path(out_dir)

    def writer(text):
        return lambda tmp: Path(tmp).write_text(text)

    files = controller_c(gains, **options)
    return write_all_atomic([(out / name, writer(text)) for name, text in files.items()])


_ROW_C = (
    """\
/* Row interface for fricjax.export_c.CRunner (ctypes): observations as double[7]. */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "fricjax_controller.h"

size_t fricjax_state_size(void) { return sizeof(fricjax_controller_state); }

static void row(const double *x, fricjax_observation *o)
{
    o->t = x[0]; o->dt = x[1]; o->q = x[2]; o->qd = x[3];
    o->q_ref = x[4]; o->qd_ref = x[5]; o->qdd_ref = x[6];
}

void fricjax_row_init(fricjax_controller_state *s, const double *x)
{
    fricjax_observation o;
    row(x, &o);
    fricjax_controller_init(s, &o);
}

double fricjax_row_step(fricjax_controller_state *s, const double *x)
{
    fricjax_observation o;
    row(x, &o);
    return fricjax_controller_step(s, &o);
}

"""
    + FINITE_STATE_C
    + """
/* fricjax_row_step that keeps the state when the new state or the effort is not finite:
   *ok = 0 and the state is as before the call (one bad row never poisons the next ones). */
double fricjax_row_step_checked(fricjax_controller_state *s, const double *x, int *ok)
{
    fricjax_controller_state saved = *s;
    double tau = fricjax_row_step(s, x);
    *ok = isfinite(tau) && finite_state(s);
    if (!*ok) *s = saved;
    return tau;
}
"""
)


class CRunner:
    """The exported C step behind :class:`fricjax.runner.Runner`'s interface, for a Python
    loop that needs microseconds: :func:`controller_c` compiled with the system C compiler
    (``cc``, or ``cc=``) into a shared library and called through ``ctypes``.

    ``step(t, q, qd, q_ref, qd_ref, qdd_ref)`` [rad, rad/s, rad/s^2] returns the commanded
    effort [N m] as a float, equal to the JAX step to rounding (tests/test_export_c.py); the
    first call initializes the state on its observation, as the ``Runner`` does.
    """

    def __init__(self, gains, *, dt=1e-3, dob_order=2, reading="consistent", cc=None):
        import ctypes
        import shutil
        import subprocess
        import tempfile

        from fricjax.errors import DataError

        cc = cc or shutil.which("cc")
        if cc is None:
            raise DataError(
                message("cc", "a C compiler on PATH", None, "install one or use fricjax.Runner")
            )
        self.dt = float(dt)
        files = controller_c(gains, dob_order=dob_order, reading=reading)
        with tempfile.TemporaryDirectory(prefix="fricjax_c_") as tmp:
            tmp = Path(tmp)
            for name, text in {**files, "row.c": _ROW_C}.items():
                (tmp / name).write_text(text)
            lib = tmp / "libfricjax_controller.so"
            r = subprocess.run(
                [cc, "-std=c99", "-O2", "-shared", "-fPIC", "-o", str(lib)]
                + [str(tmp / "fricjax_controller.c"), str(tmp / "row.c"), "-lm"],
                capture_output=True,
                text=True,
            )
            if r.returncode != 0:
                raise DataError(
                    message("cc", "a compiled controller", r.stderr.strip()[:200], "check cc")
                )
            self._lib = ctypes.CDLL(str(lib))  # loaded: the file may go
        dp = ctypes.POINTER(ctypes.c_double)
        self._lib.fricjax_state_size.restype = ctypes.c_size_t
        self._lib.fricjax_row_step.restype = ctypes.c_double
        self._lib.fricjax_row_step.argtypes = [ctypes.c_void_p, dp]
        self._lib.fricjax_row_init.argtypes = [ctypes.c_void_p, dp]
        self._lib.fricjax_row_step_checked.restype = ctypes.c_double
        self._lib.fricjax_row_step_checked.argtypes = [
            ctypes.c_void_p, dp, ctypes.POINTER(ctypes.c_int)
        ]  # fmt: skip
        self._ok = ctypes.c_int(1)
        self._okp = ctypes.byref(self._ok)
        self._state = ctypes.create_string_buffer(max(8, int(self._lib.fricjax_state_size())))
        self._x = np.zeros(7)
        self._xp = self._x.ctypes.data_as(dp)
        self._step, self._init = self._lib.fricjax_row_step, self._lib.fricjax_row_init
        self._started = False

    def reset(self, t, q, qd, q_ref, qd_ref, qdd_ref, dt=None) -> None:
        """Initialize the state on this observation (``fricjax_controller_init``)."""
        self._x[:] = (t, self.dt if dt is None else dt, q, qd, q_ref, qd_ref, qdd_ref)
        self._init(self._state, self._xp)
        self._started = True

    def step(self, t, q, qd, q_ref, qd_ref, qdd_ref, dt=None) -> float:
        """Commanded effort [N m] of this period (see :meth:`fricjax.runner.Runner.step`)."""
        x = self._x
        x[0], x[1], x[2], x[3], x[4], x[5], x[6] = (
            t,
            self.dt if dt is None else dt,
            q,
            qd,
            q_ref,
            qd_ref,
            qdd_ref,
        )
        if not self._started:
            self._init(self._state, self._xp)
            self._started = True
        return self._step(self._state, self._xp)

    def step_row(self, row) -> float:
        """:meth:`step` on a float64 array ``(7,)`` in the order ``t, dt, q, qd, q_ref,
        qd_ref, qdd_ref``."""
        self._x[:] = row
        if not self._started:
            self._init(self._state, self._xp)
            self._started = True
        return self._step(self._state, self._xp)

    def step_row_checked(self, row) -> float | None:
        """:meth:`step_row` that keeps the state when the new state or the effort is not finite:
        returns None and the runner is as it was (as
        :meth:`fricjax.runner.Runner.step_row_checked`)."""
        self._x[:] = row
        if not self._started:
            self._init(self._state, self._xp)
            self._started = True
        tau = self._lib.fricjax_row_step_checked(self._state, self._xp, self._okp)
        return tau if self._ok.value else None
