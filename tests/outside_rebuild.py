"""The sampled closed loop of a design rebuilt with python-control alone, from the equations of
docs/models.md and the control laws of docs/architectures.md (no mmtool plant, controller or
margin code): the independent check of the contact-state certificate (docs/tuning.md section 10),
used by tests/test_contact_states.py and benchmarks/certify_run.py."""

from __future__ import annotations

import control
import numpy as np

__all__ = ["rebuilt_poles", "FACTORS"]

#: The multiples of the nominal k_env the issue's check uses.
FACTORS = (0.0, 0.01, 0.1, 0.3, 1.0, 3.0, 10.0)


def rebuilt_poles(ax, arch, gains, T=1e-3):
    """The closed loop's poles rebuilt with python-control from the equations of docs/models.md and
    the control laws of docs/architectures.md (no mmtool plant or controller code): the plant under
    a ZOH at T, the controller by Tustin, the robot's latency and hold on the macro command."""
    s = control.tf("s")
    fx, ke = ax.flexure, ax.k_env
    lp = lambda g: g.K * g.wc ** 2 / (s ** 2 + 2 * g.zeta * g.wc * s + g.wc ** 2)  # noqa: E731
    dpoly = [fx.m, fx.c, fx.k + ke]
    uses_micro = arch != "rb"
    blocks = [control.tf2ss(lp(ax.macro), inputs="u_M", outputs="v_M"),
              control.tf2ss(1 / s, inputs="v_M", outputs="x_M")]
    if uses_micro:  # the flexure as one block, its denominator once (a minimal realization of order 2)
        blocks += [control.tf2ss(lp(ax.micro_active), inputs="u_a", outputs="v_a"),
                   control.tf2ss(1 / s, inputs="v_a", outputs="xa"),
                   control.tf2ss(control.tf([[[fx.c, fx.k], [-fx.m, 0.0, -ke]]], [[dpoly, dpoly]]),
                                 inputs=["xa", "x_M"], outputs="xp")]
    else:           # rb holds the micro: xa = 0
        blocks.append(control.tf2ss(control.tf([-fx.m, 0.0, -ke], dpoly), inputs="x_M", outputs="xp"))
    if ke > 0:
        blocks.append(control.tf2ss(control.tf([ke], [1]), inputs="x_M", outputs="F1"))
        blocks.append(control.tf2ss(control.tf([ke], [1]), inputs="xp", outputs="F2"))
        blocks.append(control.summing_junction(["F1", "F2"], "F"))
        ys = ["F", "xp"]
    else:
        ys = ["xp"]
    us = ["u_M", "u_a"] if uses_micro else ["u_M"]
    P = control.interconnect(blocks, inputs=us, outputs=ys)
    Pd = control.c2d(P, T, "zoh")
    # measured signals with F_des = xp_des = 0: e_F = -F, xp_des - xp = -xp, xp - xp_des = xp
    eF_row = np.array([[-1.0, 0.0]]) if ke > 0 else np.zeros((1, 1))
    xp_row = np.array([[0.0, 1.0]]) if ke > 0 else np.array([[1.0]])
    Y = control.ss([], [], [], np.vstack([eF_row, xp_row]), T)  # [e_F; xp] from the plant's outputs
    g = gains
    if arch == "unified":
        pd = g["k_x"] + g["c_x"] * s / (g["T_filter"] * s + 1)
        K = [[1 / g["c_F_M"], 0.0], [1 / g["c_F_mu"], -pd]]     # inputs e_F, xp; xp_des - xp = -xp
    elif arch == "lf":
        pd = g["k_p"] + g["k_d"] * s / (g["T_filter"] * s + 1)
        K = [[0.0, pd], [1 / g["c_F"], 0.0]]
    else:
        K = [[1 / g["c_F"], 0.0]]
    K = [[control.tf([k], [1.0]) if isinstance(k, float) else k for k in row] for row in K]
    Kd = control.c2d(control.ss(control.tf([[list(k.num[0][0]) for k in row] for row in K],
                                           [[list(k.den[0][0]) for k in row] for row in K])), T, "tustin")
    n, D = int(round(ax.robot.period_s / T)), int(round(ax.robot.delay_s / T))
    mac = control.ss(control.tf([1.0], [1.0] + [0.0] * D, T) * control.tf([1.0 / n] * n, [1.0] + [0.0] * (n - 1), T))
    W = control.append(mac, control.ss([], [], [], [[1.0]], T)) if uses_micro else mac
    loop = Kd * Y * Pd * W                                       # commands in -> commands out
    return control.feedback(loop, control.ss([], [], [], np.eye(len(us)), T), sign=1).poles()


