"""The compiled stepping loop of the three-axis emulator (numba, ``cache=True``).

Same semantics as documented in :mod:`mmtool.emulator.assembly.emulator3`; the controllers'
difference equations are those of :class:`mmtool.architectures.discrete.DiscreteRuntime`
(direct form II transposed, same operation order), passed as coefficient arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_VM, _AM, _XM, _VA, _AA, _XA, _XP, _VP = range(8)

# status codes
OK, DIVERGED, NONFINITE = 0, 1, 2


@njit(cache=True)
def _contact(X, Y, Z, snapped, depth, clear, chamf, cx, cy, snap, tops, out):
    """Fills ``out`` = [has_support, support, slope_x, slope_y, wall_x, wall_y, stage]."""
    ns = depth.size
    s = 0
    while s + 1 < ns and Z >= tops[s + 1]:
        s += 1
    px = 0.0
    py = 0.0
    for j in range(s):
        if math.isnan(snap[j]):
            ex = X - cx[j]
            ey = Y - cy[j]
            d = math.hypot(ex, ey)
            if d > clear[j]:
                px += ex * (d - clear[j]) / d
                py += ey * (d - clear[j]) / d
    out[2] = 0.0
    out[3] = 0.0
    out[6] = s
    z0 = tops[s]
    if not math.isnan(snap[s]):
        nclip = 0
        for j in range(s + 1):
            if not math.isnan(snap[j]):
                nclip += 1
        out[0] = 0.0 if snapped >= nclip else 1.0
        out[1] = z0
        out[4] = px
        out[5] = py
        return
    ex = X - cx[s]
    ey = Y - cy[s]
    d = math.hypot(ex, ey)
    c = clear[s]
    b = chamf[s]
    if Z >= z0 + b:
        if d > c:
            px += ex * (d - c) / d
            py += ey * (d - c) / d
        out[0] = 0.0
        out[1] = 0.0
    elif d <= c:
        out[0] = 0.0
        out[1] = 0.0
    elif d >= c + b:
        out[0] = 1.0
        out[1] = z0
    else:
        out[0] = 1.0
        out[1] = z0 + c + b - d
        out[2] = -ex / d
        out[3] = -ey / d
    out[4] = px
    out[5] = py


@njit(cache=True)
def _spiral(t, pitch, speed, T, out):
    tt = max(t, 0.0)
    tf = tt - 2.0 * T * math.floor(tt / (2.0 * T))
    if tf > T:
        tf = 2.0 * T - tf
    th = math.sqrt(4.0 * math.pi * speed * tf / pitch)
    r = pitch * th / (2.0 * math.pi)
    out[0] = r * math.cos(th)
    out[1] = r * math.sin(th)


@njit(cache=True)
def run_kernel(Kall, x0, n, dt, S, top, Fd, noise,
               blk_axis, blk_in, blk_out, blk_n, blk_b, blk_a, blk_off, nz_state,
               micro_search, has_search, pitch, speed, T,
               depth, clear, chamf, cx, cy, snap, tops, engage_z, total_z,
               ke, rom, vmax, vmM, end_stops, R, D, mu, stop_at_insert, xbound, vbound, log):
    """Run up to ``n`` controller samples; returns (samples logged, t_engage index, t_insert
    index, status, status axis, snap indices array, number of snaps)."""
    x = x0.copy()
    xn = np.zeros(24)
    zin = np.zeros(36)
    geo = np.zeros(7)
    sp = np.zeros(2)
    zst = np.zeros(nz_state)
    Q = 64
    q_due = np.zeros((3, Q), dtype=np.int64)
    q_val = np.zeros((3, Q))
    q_head = np.zeros(3, dtype=np.int64)
    q_cnt = np.zeros(3, dtype=np.int64)
    uM_app = np.zeros(3)
    stop = np.zeros(3, dtype=np.int64)
    cmdM = np.zeros(3)
    cmda = np.zeros(3)
    F = np.zeros(3)
    xM0 = np.array([x[_XM], x[8 + _XM], x[16 + _XM]])
    snaps = np.zeros(16, dtype=np.int64)
    nsnap = 0
    snapped = 0
    k_eng = -1
    k_ins = -1
    lat_on = False
    ax_ = 0.0
    ay_ = 0.0
    frozen = False
    fsx = 0.0
    fsy = 0.0
    spx_prev = 0.0
    spy_prev = 0.0
    kx = ke[0]
    ky = ke[1]
    kz = ke[2]
    nblk = blk_axis.size
    logged = 0
    for k in range(n):
        t = k * dt
        X = x[_XM] + x[_XP]
        Y = x[8 + _XM] + x[8 + _XP]
        Z = x[16 + _XM] + x[16 + _XP] - top
        _contact(X, Y, Z, snapped, depth, clear, chamf, cx, cy, snap, tops, geo)
        sup = geo[0] > 0.5
        Fz = kz * (Z - geo[1]) if (sup and Z > geo[1]) else 0.0
        st = int(geo[6])
        if sup and not math.isnan(snap[st]) and Fz >= snap[st]:
            snapped += 1
            if nsnap < 16:
                snaps[nsnap] = k
                nsnap += 1
            _contact(X, Y, Z, snapped, depth, clear, chamf, cx, cy, snap, tops, geo)
            sup = geo[0] > 0.5
            Fz = kz * (Z - geo[1]) if (sup and Z > geo[1]) else 0.0
        if Fz > 0.0 and mu > 0.0:
            if not lat_on:
                lat_on = True
                ax_ = X
                ay_ = Y
        else:
            lat_on = False
        # chamfer: explicit lateral push; walls: springs of the axis's k_env anchored at the wall
        # point (exact over the step, like the friction's tangential spring)
        fx = geo[2] * Fz
        fy = geo[3] * Fz
        wx_on = geo[4] != 0.0
        wy_on = geo[5] != 0.0
        wx = X - geo[4]
        wy = Y - geo[5]
        Ftx = kx * (X - ax_) if lat_on else 0.0
        Fty = ky * (Y - ay_) if lat_on else 0.0
        F[0] = Ftx + (kx * geo[4]) - fx
        F[1] = Fty + (ky * geo[5]) - fy
        nx = (1 if lat_on else 0) + (1 if wx_on else 0)
        ny = (1 if lat_on else 0) + (1 if wy_on else 0)
        # spring anchors: one spring at its anchor, two springs (2 k) at the mean anchor
        if nx == 2:
            sxa = 0.5 * (ax_ + wx)
        elif wx_on:
            sxa = wx
        else:
            sxa = ax_
        if ny == 2:
            sya = 0.5 * (ay_ + wy)
        elif wy_on:
            sya = wy
        else:
            sya = ay_
        F[2] = Fz
        log[k, 0] = t
        log[k, 1] = X
        log[k, 2] = Y
        log[k, 3] = Z
        log[k, 4] = F[0]
        log[k, 5] = F[1]
        log[k, 6] = Fz
        for i in range(3):
            log[k, 7 + i] = x[8 * i + _XM]
            log[k, 10 + i] = x[8 * i + _XP]
        logged = k + 1
        if k_eng < 0 and Z >= engage_z:
            k_eng = k
        if k_ins < 0 and Z >= total_z:
            k_ins = k
            if stop_at_insert:
                break
        for i in range(3):
            o = 8 * i
            if not (abs(x[o + _XM] - xM0[i]) < xbound and abs(x[o + _VM]) < vbound
                    and abs(x[o + _XA]) < xbound and abs(x[o + _XP]) < xbound):
                return logged, k_eng, k_ins, DIVERGED, i, snaps, nsnap
        # search references
        if has_search and k_eng < 0:
            _spiral(t, pitch, speed, T, sp)
            sx = sp[0]
            sy = sp[1]
        else:
            if not frozen:
                frozen = True
                if has_search:
                    _spiral(t, pitch, speed, T, sp)
                    fsx = sp[0]
                    fsy = sp[1]
            sx = fsx
            sy = fsy
        # controllers (DF2T, the operation order of DiscreteRuntime)
        for i in range(3):
            cmdM[i] = 0.0
            cmda[i] = 0.0
        for j in range(nblk):
            i = blk_axis[j]
            o = 8 * i
            Fm = F[i] + noise[k, i]
            xpm = x[o + _XP] + noise[k, 3 + i]
            xd = 0.0
            if i < 2 and micro_search:
                xd = sx if i == 0 else sy
            if blk_in[j] == 0:
                u = Fd[i] - Fm
            elif blk_in[j] == 1:
                u = xd - xpm
            else:
                u = xpm - xd
            nn = blk_n[j]
            off = blk_off[j]
            if nn == 0:
                y = blk_b[j, 0] * u
            else:
                y = blk_b[j, 0] * u + zst[off]
                for m in range(1, nn + 1):
                    v = blk_b[j, m] * u - blk_a[j, m] * y
                    if m < nn:
                        v = v + zst[off + m]
                    zst[off + m - 1] = v
            if blk_out[j] == 0:
                cmdM[i] += y
            else:
                cmda[i] += y
        for i in range(3):
            uM = cmdM[i]
            ua = cmda[i]
            if i < 2 and not micro_search and has_search:
                uM += ((sx if i == 0 else sy) - (spx_prev if i == 0 else spy_prev)) / dt
            if not (abs(uM) < 1e300 and abs(ua) < 1e300):
                return logged, k_eng, k_ins, NONFINITE, i, snaps, nsnap
            if ua > vmax[i]:
                ua = vmax[i]
            elif ua < -vmax[i]:
                ua = -vmax[i]
            if uM > vmM:
                uM = vmM
            elif uM < -vmM:
                uM = -vmM
            if stop[i] != 0 and ua * stop[i] < 0.0:
                stop[i] = 0
            cmdM[i] = uM
            cmda[i] = ua
        spx_prev = sx
        spy_prev = sy
        xs2 = top + (geo[1] if sup else 0.0)
        for sub in range(S):
            step = k * S + sub
            for i in range(3):
                if R[i] == 1 and D[i] == 0:
                    uM_app[i] = cmdM[i]
                else:
                    if step % R[i] == 0:
                        pos = (q_head[i] + q_cnt[i]) % Q
                        q_due[i, pos] = step + D[i]
                        q_val[i, pos] = cmdM[i]
                        q_cnt[i] += 1
                    while q_cnt[i] > 0 and q_due[i, q_head[i]] <= step:
                        uM_app[i] = q_val[i, q_head[i]]
                        q_head[i] = (q_head[i] + 1) % Q
                        q_cnt[i] -= 1
            zin[24] = uM_app[0]
            zin[25] = cmda[0]
            zin[26] = sxa
            zin[27] = fx
            zin[28] = uM_app[1]
            zin[29] = cmda[1]
            zin[30] = sya
            zin[31] = fy
            zin[32] = uM_app[2]
            zin[33] = cmda[2]
            zin[34] = xs2
            zin[35] = 0.0
            for i in range(3):
                if i == 0:
                    c = nx
                elif i == 1:
                    c = ny
                else:
                    c = 1 if Fz > 0.0 else 0
                K = Kall[i, c, stop[i] + 1]
                o = 8 * i
                b = 24 + 4 * i
                for r in range(8):
                    acc = 0.0
                    for q in range(8):
                        acc += K[r, q] * x[o + q]
                    acc += K[r, 8] * zin[b] + K[r, 9] * zin[b + 1] + K[r, 10] * zin[b + 2] + K[r, 11] * zin[b + 3]
                    xn[o + r] = acc
            for q in range(24):
                x[q] = xn[q]
            if end_stops:
                for i in range(3):
                    o = 8 * i
                    if stop[i] == 0 and (x[o + _XA] > rom[i] or x[o + _XA] < -rom[i]):
                        stop[i] = 1 if x[o + _XA] > 0 else -1
                        x[o + _XA] = stop[i] * rom[i]
                        x[o + _VA] = 0.0
                        x[o + _AA] = 0.0
            if lat_on:  # friction: the anchor slides when the tangential force exceeds mu N
                Xn = x[_XM] + x[_XP]
                Yn = x[8 + _XM] + x[8 + _XP]
                Zn = x[16 + _XM] + x[16 + _XP] - top
                N = kz * (Zn - geo[1]) if (sup and Zn > geo[1]) else 0.0
                tx = kx * (Xn - ax_)
                ty = ky * (Yn - ay_)
                ft = math.hypot(tx, ty)
                lim = mu * N
                if ft > lim:
                    rr = lim / ft
                    ax_ = Xn - tx * rr / kx
                    ay_ = Yn - ty * rr / ky
    return logged, k_eng, k_ins, OK, -1, snaps, nsnap
