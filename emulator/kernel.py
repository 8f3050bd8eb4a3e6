"""The compiled stepping loop of :class:`~mmtool.emulator.plant.AxisEmulator` (numba).

:meth:`AxisEmulator.run <mmtool.emulator.plant.AxisEmulator.run>` steps the plant in
Python when the controller is an arbitrary callable (about 9 us per controller sample).
A controller whose commands are a *linear program* -- the discretized blocks of an
architecture (:class:`~mmtool.emulator.controllers.ArchitectureController`) or a command
player -- describes itself as a :class:`LinearProgram`, and then the same loop runs
compiled (:func:`run_kernel`, well under 1 us per sample): the same operations in the
same order, so the results equal the Python loop's (``tests/test_emulator_kernel.py``
checks it bit for bit on runs with many contact and end-stop events):

- the plant step is the same ``numpy.dot`` of the same exactly discretized matrix
  (numba calls the same BLAS ``dgemv``);
- the controller's difference equations are those of
  :class:`~mmtool.architectures.discrete.DiscreteRuntime`, term by term in the order of
  its generated code (zero coefficients skipped as there);
- sensor noise, quantization (round half to even), the micro and robot velocity limits,
  the robot's period and latency queue, the end stop's release and the divergence bounds
  are those of the Python loop.

Events (a step that ends in another contact state or beyond the range of motion) are
located by the same bisection as ``AxisEmulator._step_with_events``, compiled
(:func:`_step_with_events`), with the matrices of every mode and level; those are computed
when an emulator meets its first event, which the kernel hands back to the Python bisection.
Divergence and non-finite commands return, and the emulator raises its usual errors.

The kernel is compiled on first use and cached on disk (``cache=True``); the first run in
a fresh environment pays the compile time (a few seconds), later processes load it
(``docs/experiments.md``, section on the emulator's speed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["LinearProgram", "block_program", "run_kernel", "DONE", "EVENT", "DIVERGED", "NONFINITE"]

#: Kernel return codes: run finished; a step ends with an event (state before the step in
#: ``z``); a state left the divergence bounds at the sample ``ist[0]``; the controller
#: returned a non-finite command (``fst[2:4]``) at the sample ``ist[0]``.
DONE, EVENT, DIVERGED, NONFINITE = 0, 1, 2, 3

#: Signals a program's inputs combine, in this order (``architectures.spec.SIGNALS`` names).
PROGRAM_SIGNALS = ("F_des", "F", "xp_des", "xp")


@dataclass
class LinearProgram:
    """A controller as arrays for :func:`run_kernel` (see the module docstring).

    Attributes
    ----------
    direct : bool
        True: the commands are ``refs[k] = (u_M, u_a)`` [m/s] (a player; no blocks).
        False: ``refs[k] = (F_des, xp_des)`` [N, m] feed the blocks.
    refs : ndarray, shape (n, 2)
        Per-sample references (or commands), for the ``n`` samples of the run.
    in_sig, in_coef, in_nterm : ndarray
        Block inputs: input ``i`` is ``sum_t in_coef[i, t] * signal[in_sig[i, t]]`` over its
        ``in_nterm[i]`` non-zero terms (signals in the order of :data:`PROGRAM_SIGNALS`).
    blk_in, blk_out, blk_n, blk_off : ndarray of int
        Per block: its input, its command (0 ``u_M``, 1 ``u_a``), its order and the offset
        of its state in ``z0``.
    blk_b, blk_a : ndarray, shape (n_blocks, max_order + 1)
        Difference-equation coefficients in powers of ``z^-1`` (``a[0] = 1``), zero padded.
    z0 : ndarray
        Controller state (direct form II transposed) before the first sample.
    done : callable
        ``done(history)`` after the run; ``history[k]`` is the controller state before sample
        ``k`` (``history[n]`` after the last), shape ``(n + 1, z0.size)``.
    """

    direct: bool
    refs: np.ndarray
    in_sig: np.ndarray
    in_coef: np.ndarray
    in_nterm: np.ndarray
    blk_in: np.ndarray
    blk_out: np.ndarray
    blk_n: np.ndarray
    blk_off: np.ndarray
    blk_b: np.ndarray
    blk_a: np.ndarray
    z0: np.ndarray
    done: Callable[[np.ndarray], None]


def block_program(blocks, signals, refs: np.ndarray, z0, done: Callable[[np.ndarray], None]) -> LinearProgram:
    """The :class:`LinearProgram` of discretized blocks.

    Parameters
    ----------
    blocks : sequence of DiscreteBlock
        :attr:`mmtool.architectures.discrete.DiscreteController.blocks`.
    signals : mapping
        ``architectures.spec.SIGNALS``: measured signal name -> (unit, {name: coefficient}).
    refs : ndarray, shape (n, 2)
        ``F_des`` [N] and ``xp_des`` [m] per sample.
    z0 : sequence of float
        The runtime's state (:attr:`DiscreteRuntime.state`).
    done : callable
        See :class:`LinearProgram`.
    """
    meas: list[str] = []
    for blk in blocks:
        if blk.input not in meas:
            meas.append(blk.input)
    nin = max(1, len(meas))
    in_sig = np.zeros((nin, len(PROGRAM_SIGNALS)), dtype=np.int64)
    in_coef = np.zeros((nin, len(PROGRAM_SIGNALS)))
    in_nterm = np.zeros(nin, dtype=np.int64)
    for i, m in enumerate(meas):
        t = 0
        for name, c in signals[m][1].items():
            if c == 0.0:
                continue
            in_sig[i, t] = PROGRAM_SIGNALS.index(name)
            in_coef[i, t] = c
            t += 1
        in_nterm[i] = t
    nb = len(blocks)
    order = max([len(b.a) - 1 for b in blocks] + [0])
    blk_b = np.zeros((max(nb, 1), order + 1))
    blk_a = np.zeros((max(nb, 1), order + 1))
    blk_in = np.zeros(max(nb, 1), dtype=np.int64)
    blk_out = np.zeros(max(nb, 1), dtype=np.int64)
    blk_n = np.zeros(max(nb, 1), dtype=np.int64)
    blk_off = np.zeros(max(nb, 1), dtype=np.int64)
    off = 0
    for j, blk in enumerate(blocks):
        n = len(blk.a) - 1
        blk_in[j] = meas.index(blk.input)
        blk_out[j] = ("u_M", "u_a").index(blk.output)
        blk_n[j] = n
        blk_off[j] = off
        blk_b[j, :len(blk.b)] = blk.b
        blk_a[j, :len(blk.a)] = blk.a
        off += n
    blk_in, blk_out, blk_n, blk_off = (a[:nb] for a in (blk_in, blk_out, blk_n, blk_off))
    return LinearProgram(direct=False, refs=np.ascontiguousarray(refs, dtype=float), in_sig=in_sig,
                         in_coef=in_coef, in_nterm=in_nterm, blk_in=blk_in, blk_out=blk_out, blk_n=blk_n,
                         blk_off=blk_off, blk_b=blk_b[:nb], blk_a=blk_a[:nb],
                         z0=np.array(z0, dtype=float).reshape(off), done=done)


def player_program(u: np.ndarray, done: Callable[[np.ndarray], None] | None = None) -> LinearProgram:
    """The :class:`LinearProgram` of a command player: ``u[k] = (u_M, u_a)`` [m/s]."""
    zi = np.zeros((0, len(PROGRAM_SIGNALS)), dtype=np.int64)
    z = np.zeros(0, dtype=np.int64)
    return LinearProgram(direct=True, refs=np.ascontiguousarray(u, dtype=float), in_sig=zi,
                         in_coef=np.zeros((0, len(PROGRAM_SIGNALS))), in_nterm=z, blk_in=z, blk_out=z,
                         blk_n=z, blk_off=z, blk_b=np.zeros((0, 1)), blk_a=np.zeros((0, 1)),
                         z0=np.zeros(0), done=done or (lambda h: None))


_KERNEL = None


def _compiled():
    global _KERNEL
    if _KERNEL is None:
        import numba

        jit = numba.njit(cache=True, nogil=True)
        global _event, _step_with_events
        _event = jit(_event)
        _step_with_events = jit(_step_with_events)
        _KERNEL = jit(_kernel)
    return _KERNEL


def run_kernel(*args) -> int:
    """Run :func:`_kernel` compiled (arguments and return code as there)."""
    return _compiled()(*args)


def _event(x, contact, stop, has_surf, xs, end_stops, rom):
    """``AxisEmulator._event``: does the state ``x`` lie in another mode than (contact, stop)?"""
    if has_surf and ((x[2] + x[6] - xs > 0.0) != (contact == 1)):
        return True
    return end_stops and stop == 0 and abs(x[5]) > rom


def _step_with_events(z, Ls, mode, bits, has_surf, xs, end_stops, rom):
    """``AxisEmulator._step_with_events`` (the same bisection with the same matrices
    ``Ls[mode, j]`` for steps ``h / 2**j``); updates ``z[:8]``, returns the new mode."""
    remaining = 1 << bits
    for _ in range(64):  # number of events within one step (a safeguard)
        if remaining <= 0:
            break
        contact = mode // 3
        stop = mode % 3 - 1
        hit = False
        for j in range(bits + 1):
            size = 1 << (bits - j)
            if not remaining & size:
                continue
            xn = np.dot(Ls[mode, j], z)
            if not _event(xn, contact, stop, has_surf, xs, end_stops, rom):
                z[:8] = xn
                remaining -= size
                continue
            used = 0
            for lvl in range(j + 1, bits + 1):
                xm = np.dot(Ls[mode, lvl], z)
                if not _event(xm, contact, stop, has_surf, xs, end_stops, rom):
                    z[:8] = xm
                    used += 1 << (bits - lvl)
            xe = np.dot(Ls[mode, bits], z)
            used += 1
            remaining -= used
            new_contact = 1 if (has_surf and (xe[2] + xe[6] - xs > 0.0)) else 0
            if end_stops and stop == 0 and abs(xe[5]) > rom:
                stop = 1 if xe[5] > 0 else -1
            if stop != 0:
                xe[5] = stop * rom
                xe[3] = 0.0
                xe[4] = 0.0
            z[:8] = xe
            mode = 3 * new_contact + stop + 1
            hit = True
            break
        if not hit:
            break
    return mode


def _kernel(ist, fst, z, Ls, levels_ready, bits, qstep, qval, prog_direct, refs, in_sig, in_coef, in_nterm, blk_in, blk_out,
            blk_n, blk_off, blk_b, blk_a, zc, zh, noise, states, flags, meas, cmd, n, S, R, D, dt, ke, rom,
            vmax, vmM, end_stops, has_surf, xs, lsb, xM0, XB, VB):
    """The stepping loop of ``AxisEmulator._loop`` over samples ``ist[0] .. n - 1``.

    ``ist = [k, sub, mode, q_head, q_count]`` and ``fst = [uM_app, ua, uM_cmd, ua_cmd, uMc]``
    carry the loop's state across returns (``sub > 0``: resume sample ``k`` at that
    integration step, its controller call done); ``mode = 3 * contact + stop + 1`` indexes
    ``Ls[mode, j]``, the mode's matrix for the step ``h / 2**j``.  Level 0 is filled for the
    current mode and its end-stop release; all levels of every mode once ``levels_ready``
    (before, an event returns to the caller).  ``z`` = [state, u_M, u_a, x_surf].
    """
    k = ist[0]
    sub0 = ist[1]
    mode = ist[2]
    qh = ist[3]
    qn = ist[4]
    cap = qstep.shape[0]
    uM_app = fst[0]
    ua = fst[1]
    uMc = fst[4]
    contact = mode // 3
    stop = mode % 3 - 1
    in_contact = contact == 1
    check_rom = end_stops and stop == 0
    K0 = Ls[mode, 0]
    simple_robot = S == 1 and R == 1 and D == 0
    lF = lsb[0]
    lp = lsb[1]
    lM = lsb[2]
    lv = lsb[3]
    nzc = zc.shape[0]
    nb = blk_in.shape[0]
    nin = in_nterm.shape[0]
    xin = np.zeros(max(nin, 1))
    sig = np.zeros(4)
    while k < n:
        if sub0 == 0:
            t = k * dt
            if not (-XB < z[2] - xM0 < XB and -VB < z[0] < VB and -XB < z[5] < XB and -XB < z[6] < XB):
                ist[0] = k
                return 2
            for i in range(8):
                states[k, i] = z[i]
            flags[k, 0] = contact
            flags[k, 1] = stop
            if in_contact:
                F = ke * (z[2] + z[6] - xs)
                if F < 0.0:
                    F = 0.0
                mF = F + noise[k, 0]
            else:
                mF = noise[k, 0]
            mp = z[6] + noise[k, 1]
            ma = z[5] + noise[k, 2]
            mM = z[2] + noise[k, 3]
            mvM = z[0] + noise[k, 4]
            mva = z[3] + noise[k, 5]
            if lF:
                mF = np.rint(mF / lF) * lF
            if lp:
                mp = np.rint(mp / lp) * lp
                ma = np.rint(ma / lp) * lp
            if lM:
                mM = np.rint(mM / lM) * lM
            if lv:
                mvM = np.rint(mvM / lv) * lv
                mva = np.rint(mva / lv) * lv
            meas[k, 0] = t
            meas[k, 1] = mF
            meas[k, 2] = mp
            meas[k, 3] = ma
            meas[k, 4] = mM
            meas[k, 5] = mvM
            meas[k, 6] = mva
            # ---- the controller
            for i in range(nzc):
                zh[k, i] = zc[i]
            if prog_direct:
                uM_cmd = refs[k, 0]
                ua_cmd = refs[k, 1]
            else:
                sig[0] = refs[k, 0]
                sig[1] = mF
                sig[2] = refs[k, 1]
                sig[3] = mp
                for i in range(nin):
                    m = in_nterm[i]
                    if m == 0:
                        xin[i] = 0.0
                    else:
                        acc = in_coef[i, 0] * sig[in_sig[i, 0]]
                        for q in range(1, m):
                            acc = acc + in_coef[i, q] * sig[in_sig[i, q]]
                        xin[i] = acc
                uM_cmd = 0.0
                ua_cmd = 0.0
                hasM = False
                hasA = False
                for j in range(nb):
                    x = xin[blk_in[j]]
                    nj = blk_n[j]
                    off = blk_off[j]
                    if nj == 0:
                        y = blk_b[j, 0] * x
                    else:
                        y = blk_b[j, 0] * x + zc[off]
                        for i in range(1, nj + 1):
                            # _linear([(x, b[i]), (y, -a[i]), (z[off + i], 1.0) if i < n]): zero terms skipped
                            first = True
                            acc = 0.0
                            c = blk_b[j, i]
                            if c != 0.0:
                                acc = c * x
                                first = False
                            c = -blk_a[j, i]
                            if c != 0.0:
                                if first:
                                    acc = c * y
                                    first = False
                                else:
                                    acc = acc + c * y
                            if i < nj:
                                if first:
                                    acc = zc[off + i]
                                    first = False
                                else:
                                    acc = acc + zc[off + i]
                            zc[off + i - 1] = acc
                    if blk_out[j] == 0:
                        if hasM:
                            uM_cmd = uM_cmd + y
                        else:
                            uM_cmd = y
                            hasM = True
                    else:
                        if hasA:
                            ua_cmd = ua_cmd + y
                        else:
                            ua_cmd = y
                            hasA = True
            if not (-1e300 < uM_cmd < 1e300 and -1e300 < ua_cmd < 1e300):
                ist[0] = k
                fst[2] = uM_cmd
                fst[3] = ua_cmd
                return 3
            ua = ua_cmd
            if ua > vmax:
                ua = vmax
            elif ua < -vmax:
                ua = -vmax
            uMc = uM_cmd
            if uMc > vmM:
                uMc = vmM
            elif uMc < -vmM:
                uMc = -vmM
            if stop != 0 and ua * stop < 0.0:  # command points inward: leave the end stop
                mode = 3 * contact + 1
                stop = 0
                K0 = Ls[mode, 0]
                check_rom = end_stops
        else:
            uM_cmd = fst[2]
            ua_cmd = fst[3]
        for sub in range(sub0, S):
            if simple_robot:
                uM_app = uMc
            else:
                step = k * S + sub
                if step % R == 0:
                    qstep[(qh + qn) % cap] = step + D
                    qval[(qh + qn) % cap] = uMc
                    qn += 1
                while qn > 0 and qstep[qh] <= step:
                    uM_app = qval[qh]
                    qh = (qh + 1) % cap
                    qn -= 1
            if sub == 0:
                cmd[k, 0] = uM_cmd
                cmd[k, 1] = ua_cmd
                cmd[k, 2] = uM_app
                cmd[k, 3] = ua
            z[8] = uM_app
            z[9] = ua
            xn = np.dot(K0, z)
            if (has_surf and ((xn[2] + xn[6] - xs > 0.0) != in_contact)) or (
                    check_rom and (xn[5] > rom or xn[5] < -rom)):
                if levels_ready:
                    mode = _step_with_events(z, Ls, mode, bits, has_surf, xs, end_stops, rom)
                    contact = mode // 3
                    stop = mode % 3 - 1
                    in_contact = contact == 1
                    check_rom = end_stops and stop == 0
                    K0 = Ls[mode, 0]
                    continue
                ist[0] = k
                ist[1] = sub
                ist[2] = mode
                ist[3] = qh
                ist[4] = qn
                fst[0] = uM_app
                fst[1] = ua
                fst[2] = uM_cmd
                fst[3] = ua_cmd
                fst[4] = uMc
                return 1
            for i in range(8):
                z[i] = xn[i]
        sub0 = 0
        k += 1
    for i in range(nzc):
        zh[n, i] = zc[i]
    ist[0] = n
    ist[1] = 0
    ist[2] = mode
    ist[3] = qh
    ist[4] = qn
    fst[0] = uM_app
    fst[1] = ua
    fst[4] = uMc
    return 0
