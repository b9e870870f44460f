"""Export fricjax's linear models as python-control ``StateSpace`` objects.

python-control is an optional extra (``pip install fricjax[interop]``); it is imported when a
function here is first called, never on ``import fricjax.interop``. With it, the usual tools
apply: ``control.bode_plot``, ``control.margin``, ``control.poles``, ``control.step_response``.

What is exported (continuous time, SI units, the conventions of docs/lmi_model.md):

* :func:`vertex_systems`: every vertex of the LMI polytope, closed by ``u = tau* = K X``:
  ``(A_i + B2_i K, B1_i, C1 + D2 K, D1)`` from the disturbance ``w`` (torque ``delta`` [N m])
  to the performance output (the position error ``e`` [rad], and ``rho tau*`` with a control
  weight); ``closed_loop=False`` gives the open vertex with inputs ``(w, u)`` and outputs
  ``(zp, X)``.
* :func:`loop_gains`: the loop transfer broken at the input ``u``, ``L_i(s) = -K (sI - A_i)^-1
  B2_i``, so that ``feedback(L_i, 1)`` has the closed-loop poles and ``control.margin(L_i)``
  gives the gain and phase margins of vertex ``i``.
* :func:`local_plant` (Fig. 3, dotted): the joint ``J s^2 q = tau - F`` with the friction of the
  local model ``i`` (``z' = alpha_i z + q'``, ``F = sigma0 z + d0 q'``), input ``tau`` [N m],
  output ``q`` [rad], state ``(z, q, q')``.
* :func:`precompensated_local_model` (Fig. 3, solid): the same joint with the observer and
  compensator of eq. 10 and 11 (the inner loop of Fig. 2) at node ``i``, input ``tau*``
  [N m], output ``e`` [rad], state ``(z, z_hat, e, e_dot)``. Closing it with the outer gain
  gives :func:`fricjax.design.loop_model.fuzzy_plant_matrix`.
"""

from __future__ import annotations

import numpy as np

from fricjax.design.loop_model import _reading, local_matrices
from fricjax.errors import ParameterError, ShapeError, message
from fricjax.plainjson import load_controller

#: The install hint of the optional dependency.
INSTALL_HINT = "pip install fricjax[interop]"


def require_control():
    """The ``control`` module (python-control), or an ``ImportError`` naming the extra."""
    try:
        import control
    except ImportError as err:
        raise ImportError(
            "python-control: expected an installed python-control (the interop extra), got "
            f"ImportError ({err}); {INSTALL_HINT}"
        ) from err
    return control


def _vertex_data(source, K):
    """``(A, B1, B2, C1, D2, D1, K)`` numpy arrays from Vertices, a controller dict or a path."""

    if hasattr(source, "A") and hasattr(source, "B2") and not isinstance(source, dict):
        A, B1, B2, C1, D2, D1 = (np.asarray(x, float) for x in source[:6])
        Kd = None
    else:
        d = source if isinstance(source, dict) and "A" in source else load_controller(source)
        A, B1, B2, C1, D2, D1 = (
            np.asarray(d[k], float) for k in ("A", "B1", "B2", "C1", "D2", "D1")
        )
        Kd = d["K"]
    K = Kd if K is None else K
    if K is not None:
        K = np.asarray(K, float)
        if K.size != B2.shape[2] * A.shape[1]:
            raise ShapeError(
                message(
                    "K",
                    f"shape ({B2.shape[2]}, {A.shape[1]})",
                    f"shape {K.shape}",
                    "pass the K of this polytope",
                )
            )
        K = K.reshape(B2.shape[2], A.shape[1])
    return A, B1, B2, C1, D2, D1, K


def _names(prefix, n):
    return [f"{prefix}[{i}]" for i in range(n)] if n > 1 else [prefix]


def vertex_systems(source, K=None, *, closed_loop: bool = True) -> list:
    """One ``control.StateSpace`` per vertex of the polytope.

    ``source``: :class:`fricjax.design.lmi.Vertices`, a controller.json dict (raw or
    :func:`fricjax.plainjson.load_controller`'s) or its path. ``K (nu, n)``: the state feedback
    ``u = K X`` (default: the file's ``K``; required for ``Vertices`` when ``closed_loop``).
    Closed loop: ``(A_i + B2_i K, B1_i, C1 + D2 K, D1)``, inputs ``w`` (``nw``), outputs ``zp``
    (``p``). Open (``closed_loop=False``): ``(A_i, [B1_i B2_i], [C1; I], [[D1, D2]; 0])``,
    inputs ``w`` then ``u``, outputs ``zp`` then the state ``X``. States ``(z_hat, e, e_dot)``
    [rad, rad, rad/s] for the proposed controller's polytope.
    """

    ct = require_control()
    A, B1, B2, C1, D2, D1, K = _vertex_data(source, K)
    m, n, nw, nu, p = A.shape[0], A.shape[1], B1.shape[2], B2.shape[2], C1.shape[0]
    states = ["z_hat", "e", "e_dot"] if n == 3 else _names("x", n)
    out = []
    if closed_loop:
        if K is None or not np.all(np.isfinite(K)):
            raise ParameterError(
                message(
                    "K",
                    "a finite state-feedback gain",
                    None if K is None else K.tolist(),
                    "pass K or a verified controller.json",
                )
            )
        for i in range(m):
            out.append(
                ct.ss(
                    A[i] + B2[i] @ K,
                    B1[i],
                    C1 + D2 @ K,
                    D1,
                    states=states,
                    inputs=_names("w", nw),
                    outputs=_names("zp", p),
                    name=f"vertex{i}_closed",
                )
            )
        return out
    for i in range(m):
        B = np.hstack([B1[i], B2[i]])
        C = np.vstack([C1, np.eye(n)])
        D = np.vstack([np.hstack([D1, D2]), np.zeros((n, nw + nu))])
        out.append(
            ct.ss(
                A[i],
                B,
                C,
                D,
                states=states,
                inputs=_names("w", nw) + _names("u", nu),
                outputs=_names("zp", p) + states,
                name=f"vertex{i}_open",
            )
        )
    return out


def loop_gains(source, K=None) -> list:
    """Per vertex the loop transfer broken at the plant input, ``L_i = -K (sI - A_i)^-1 B2_i``
    (``control.StateSpace``, ``nu`` inputs and outputs, negative-feedback convention): the
    closed loop ``u = K X`` is ``feedback(L_i, I)``, so ``control.margin(L_i)`` gives vertex
    ``i``'s gain and phase margins. ``source``, ``K`` as in :func:`vertex_systems`."""
    ct = require_control()
    A, _, B2, _, _, _, K = _vertex_data(source, K)
    if K is None:
        raise ParameterError(
            message("K", "a state-feedback gain", None, "pass K or a controller.json")
        )
    nu = B2.shape[2]
    return [
        ct.ss(
            A[i],
            B2[i],
            -K,
            np.zeros((nu, nu)),
            inputs=_names("u", nu),
            outputs=_names("-Kx", nu),
            name=f"vertex{i}_loop",
        )
        for i in range(A.shape[0])
    ]


def local_plant_matrices(fuzzy, inertia, i: int):
    """``(A (3, 3), B (3, 1), C (1, 3))`` of :func:`local_plant` (numpy)."""
    alpha = float(np.asarray(fuzzy.alpha)[i])
    s0, d0, J = float(fuzzy.sigma0), float(fuzzy.d0), float(inertia)
    A = np.array([[alpha, 0.0, 1.0], [0.0, 0.0, 1.0], [-s0 / J, 0.0, -d0 / J]])
    return A, np.array([[0.0], [0.0], [1.0 / J]]), np.array([[0.0, 1.0, 0.0]])


def local_plant(fuzzy, inertia, i: int):
    """The joint with the friction of local model ``i`` (Fig. 3, before precompensation).

    ``J q'' = tau - F``, ``z' = alpha_i z + q'``, ``F = sigma0 z + d0 q'``
    (:class:`fricjax.fuzzy.FuzzyParams` ``fuzzy``, node ``i``; ``inertia`` the rigid inertia
    [kg m^2]). ``control.StateSpace`` from ``tau`` [N m] to ``q`` [rad], state ``(z, q, q')``;
    its transfer function is ``q/tau = 1 / (J s^2 + d0 s + sigma0 s / (s - alpha_i))``.
    """
    ct = require_control()
    A, B, C = local_plant_matrices(fuzzy, inertia, i)
    return ct.ss(
        A, B, C, 0.0, states=["z", "q", "qd"], inputs=["tau"], outputs=["q"], name=f"plant_node{i}"
    )


def precompensated_matrices(
    gains, inertia, i: int, *, dsigma0: float = 0.0, dd0: float = 0.0, reading="consistent"
):
    """``(A (4, 4), B (4, 1), C (1, 4))`` of :func:`precompensated_local_model` (numpy).

    Built from :func:`fricjax.design.loop_model.local_matrices` (the model of the controller's code)
    with the plant's own friction state added, as in
    :func:`fricjax.design.loop_model.fuzzy_plant_matrix`.
    """

    rd = _reading(reading)
    fz = gains.fuzzy
    J = float(inertia)
    A3, _, B2 = local_matrices(gains, J, i, 0.0, 0.0, rd)
    A = np.zeros((4, 4))
    A[0, 0], A[0, 3] = float(np.asarray(fz.alpha)[i]), 1.0
    A[1:, 1:] = A3
    # the compensator's sigma0 z_hat + d0 e_dot acts; the plant's friction is its own state z
    A[3, 1] += float(fz.sigma0) / J
    A[3, 0] -= (float(fz.sigma0) + dsigma0) / J
    A[3, 3] -= dd0 / J
    B = np.vstack([[0.0], B2])
    C = np.array([[0.0, 0.0, 1.0, 0.0]])
    return A, B, C


def precompensated_local_model(
    gains, inertia, i: int, *, dsigma0: float = 0.0, dd0: float = 0.0, reading="consistent"
):
    """The joint of :func:`local_plant` with the inner loop of Fig. 2 (Fig. 3, solid line).

    At node ``i`` (memberships frozen), with the observer of eq. 10 and the torque
    ``tau = 2 lambda tau* + s_k kappa'_i e + sigma0 z_hat + d0 e_dot`` of eq. 11 (``gains`` a
    :class:`fricjax.controllers.ProposedGains`; its ``k_p, k_d, k_z`` are *not* used: the outer
    loop is open), the plant friction being the local model with ``sigma0 + dsigma0`` [N m/rad],
    ``d0 + dd0`` [N m s/rad]. Regulation form (``q_ref = 0``, ``e = q``). ``control.StateSpace``
    from ``tau*`` [N m] to ``e`` [rad], state ``(z, z_hat, e, e_dot)``. Closed by the outer
    gain (``tau* = K X`` on ``(z_hat, e, e_dot)``) its matrix is
    :func:`fricjax.design.loop_model.fuzzy_plant_matrix`.
    """
    ct = require_control()
    A, B, C = precompensated_matrices(gains, inertia, i, dsigma0=dsigma0, dd0=dd0, reading=reading)
    return ct.ss(
        A,
        B,
        C,
        0.0,
        states=["z", "z_hat", "e", "e_dot"],
        inputs=["tau*"],
        outputs=["e"],
        name=f"precompensated_node{i}",
    )
