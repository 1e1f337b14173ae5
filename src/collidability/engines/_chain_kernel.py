"""Compiled forward dynamics and integration of a tree of 1-DoF joints (Eq. 40).

Featherstone's articulated-body algorithm in each joint's own frame, in Pinocchio's conventions:
a spatial motion is ``(v, w)`` (linear, then angular), a force ``(f, n)``; ``liMi = (R, p)`` maps
child coordinates to the parent's, ``x_parent = R x_child + p``. Pinocchio's ``aba`` and
``integrate`` are the reference (:func:`collidability.simulation.integrate_step`);
``tests/test_engines.py`` holds these kernels to them.

The arrays are packed so that a call unboxes few of them (numba's dispatch costs about 0.3 us
per array). Joint 0 is the universe; DoF ``i - 1`` belongs to joint ``i``.

- ``model_int`` (3, n): parents, kind (0 revolute, 1 prismatic, 2 continuous: a revolute joint
  whose configuration is ``(cos, sin)``, Pinocchio's ``RevoluteUnbounded``), and the joint's first
  index into ``q`` (``nq >= nv``: a continuous joint takes two).
- ``model_float`` (n, 51): per joint, the joint placement's rotation (9, row-major) and
  translation (3), the axis in the joint frame (3), the spatial inertia in the joint frame
  (36, row-major, Pinocchio's ``Inertia.matrix()``); row 0 holds the world-frame gravity in 0:3.
- ``work`` (n, :data:`WORK_WIDTH`) and ``scratch`` (:func:`scratch_size`): workspace.
"""

from __future__ import annotations

import math

from numba import njit

MODEL_WIDTH = 51
# work columns: R 0:9, p 9:12, velocity 12:18, bias 18:24, IA 24:60, pA 60:66, U 66:72, acc 72:78, D 78, u 79
WORK_WIDTH = 80
_R, _P, _VEL, _BIAS, _IA, _PA, _U, _ACC, _D, _UU = 0, 9, 12, 18, 24, 60, 66, 72, 78, 79
# scratch: Ia 0:36, rotated blocks 36:72, pa 72:78, base 78:84, tmp 84:93, then the RK4 stages (6 nv)
_STAGES = 93


def scratch_size(nv: int) -> int:
    """The length of the ``scratch`` array for ``nv`` DoFs (RK4's stages: four accelerations, a
    configuration of up to ``2 nv``, and three velocities)."""
    return _STAGES + 9 * nv


@njit(cache=True, error_model="numpy", inline="always")
def _joint_transform(kind, mf, i, q, iq, w):
    """``liMi(q) = jointPlacement * jointMotion(q)`` into ``w[i, 0:9]`` (R) and ``w[i, 9:12]`` (p);
    the joint's configuration starts at ``q[iq]``."""
    x, y, z = mf[i, 12], mf[i, 13], mf[i, 14]
    if kind != 1:  # revolute: Rodrigues' formula about the unit axis, of an angle or of (cos, sin)
        if kind == 0:
            c, s = math.cos(q[iq]), math.sin(q[iq])
        else:  # continuous: Pinocchio takes (cos, sin) as they are, unnormalised
            c, s = q[iq], q[iq + 1]
        C = 1.0 - c
        J00, J01, J02 = c + x * x * C, x * y * C - z * s, x * z * C + y * s
        J10, J11, J12 = y * x * C + z * s, c + y * y * C, y * z * C - x * s
        J20, J21, J22 = z * x * C - y * s, z * y * C + x * s, c + z * z * C
        for r in range(3):
            a0, a1, a2 = mf[i, 3 * r], mf[i, 3 * r + 1], mf[i, 3 * r + 2]
            w[i, 3 * r] = a0 * J00 + a1 * J10 + a2 * J20
            w[i, 3 * r + 1] = a0 * J01 + a1 * J11 + a2 * J21
            w[i, 3 * r + 2] = a0 * J02 + a1 * J12 + a2 * J22
            w[i, 9 + r] = mf[i, 9 + r]
    else:  # prismatic: translation q along the axis
        for r in range(3):
            for k in range(3):
                w[i, 3 * r + k] = mf[i, 3 * r + k]
            w[i, 9 + r] = mf[i, 9 + r] + q[iq] * (mf[i, 3 * r] * x + mf[i, 3 * r + 1] * y + mf[i, 3 * r + 2] * z)


@njit(cache=True, error_model="numpy", inline="always")
def _motion_to_child(w, i, m, m_off, out, out_off):
    """``out[out_off:+6] = liMi^-1 . m[m_off:+6]``: v_child = R^T (v - p x w), w_child = R^T w."""
    wx, wy, wz = m[m_off + 3], m[m_off + 4], m[m_off + 5]
    px, py, pz = w[i, 9], w[i, 10], w[i, 11]
    vx = m[m_off] - (py * wz - pz * wy)
    vy = m[m_off + 1] - (pz * wx - px * wz)
    vz = m[m_off + 2] - (px * wy - py * wx)
    for k in range(3):
        r0, r1, r2 = w[i, k], w[i, 3 + k], w[i, 6 + k]  # column k of R
        out[out_off + k] = r0 * vx + r1 * vy + r2 * vz
        out[out_off + 3 + k] = r0 * wx + r1 * wy + r2 * wz


@njit(cache=True, error_model="numpy", inline="always")
def _forward_pass(parents, kinds, idx_q, mf, w, sc, q, v, i):
    """Joint ``i``'s ``liMi``, its spatial velocity ``v_i``, the velocity-product acceleration
    ``c_i = v_i x (S qd_i)``, ``IA_i = I_i`` and ``pA_i = v_i x* (I_i v_i)``, into ``w[i]``."""
    dof = i - 1
    kind = kinds[i]
    _joint_transform(kind, mf, i, q, idx_q[i], w)
    lam = parents[i]
    if lam > 0:
        _motion_to_child(w, i, w[lam], _VEL, w[i], _VEL)
    else:
        for k in range(6):
            w[i, _VEL + k] = 0.0
    qd = v[dof]
    ax, ay, az = mf[i, 12] * qd, mf[i, 13] * qd, mf[i, 14] * qd
    off = _VEL if kind == 1 else _VEL + 3
    w[i, off] += ax
    w[i, off + 1] += ay
    w[i, off + 2] += az
    vx, vy, vz = w[i, _VEL], w[i, _VEL + 1], w[i, _VEL + 2]
    wx, wy, wz = w[i, _VEL + 3], w[i, _VEL + 4], w[i, _VEL + 5]
    if kind == 1:  # c = (v, w) x (s, 0) = (w x s, 0)
        w[i, _BIAS], w[i, _BIAS + 1], w[i, _BIAS + 2] = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax
        w[i, _BIAS + 3] = w[i, _BIAS + 4] = w[i, _BIAS + 5] = 0.0
    else:  # c = (v, w) x (0, s) = (v x s, w x s)
        w[i, _BIAS], w[i, _BIAS + 1], w[i, _BIAS + 2] = vy * az - vz * ay, vz * ax - vx * az, vx * ay - vy * ax
        w[i, _BIAS + 3], w[i, _BIAS + 4], w[i, _BIAS + 5] = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax
    for r in range(6):
        acc = 0.0
        for k in range(6):
            value = mf[i, 15 + 6 * r + k]
            w[i, _IA + 6 * r + k] = value
            acc += value * w[i, _VEL + k]
        sc[84 + r] = acc
    fx, fy, fz, nx, ny, nz = sc[84], sc[85], sc[86], sc[87], sc[88], sc[89]
    w[i, _PA] = wy * fz - wz * fy
    w[i, _PA + 1] = wz * fx - wx * fz
    w[i, _PA + 2] = wx * fy - wy * fx
    w[i, _PA + 3] = wy * nz - wz * ny + vy * fz - vz * fy
    w[i, _PA + 4] = wz * nx - wx * nz + vz * fx - vx * fz
    w[i, _PA + 5] = wx * ny - wy * nx + vx * fy - vy * fx


@njit(cache=True, error_model="numpy")
def aba(model_int, model_float, work, scratch, q, v, tau, qddot):
    """``qddot = M(q)^-1 (tau - C(q, v) v - G(q))`` (nv,) by the articulated-body algorithm."""
    n = model_int.shape[1]
    parents, kinds, idx_q = model_int[0], model_int[1], model_int[2]
    mf, w, sc = model_float, work, scratch
    for i in range(1, n):
        _forward_pass(parents, kinds, idx_q, mf, w, sc, q, v, i)
    for i in range(n - 1, 0, -1):
        dof = i - 1
        off = 0 if kinds[i] == 1 else 3
        sx, sy, sz = mf[i, 12], mf[i, 13], mf[i, 14]
        for r in range(6):
            base_r = _IA + 6 * r + off
            w[i, _U + r] = w[i, base_r] * sx + w[i, base_r + 1] * sy + w[i, base_r + 2] * sz
        d = w[i, _U + off] * sx + w[i, _U + off + 1] * sy + w[i, _U + off + 2] * sz
        w[i, _D] = d
        uu = tau[dof] - (w[i, _PA + off] * sx + w[i, _PA + off + 1] * sy + w[i, _PA + off + 2] * sz)
        w[i, _UU] = uu
        lam = parents[i]
        if lam == 0:
            continue
        inv_d = 1.0 / d
        # Ia = IA - U U^T / D (sc[0:36]); pa = pA + Ia c + U u / D (sc[72:78])
        for r in range(6):
            for k in range(6):
                sc[6 * r + k] = w[i, _IA + 6 * r + k] - w[i, _U + r] * w[i, _U + k] * inv_d
        for r in range(6):
            s = w[i, _PA + r] + w[i, _U + r] * uu * inv_d
            for k in range(6):
                s += sc[6 * r + k] * w[i, _BIAS + k]
            sc[72 + r] = s
        _add_to_parent(w, i, lam, sc)
    for k in range(3):
        sc[78 + k] = -mf[0, k]  # gravity as an upward acceleration of the universe
        sc[81 + k] = 0.0
    for i in range(1, n):
        dof = i - 1
        lam = parents[i]
        if lam == 0:
            _motion_to_child(w, i, sc, 78, w[i], _ACC)
        else:
            _motion_to_child(w, i, w[lam], _ACC, w[i], _ACC)
        ua = 0.0
        for r in range(6):
            w[i, _ACC + r] += w[i, _BIAS + r]
            ua += w[i, _U + r] * w[i, _ACC + r]
        qdd = (w[i, _UU] - ua) / w[i, _D]
        qddot[dof] = qdd
        off = _ACC if kinds[i] == 1 else _ACC + 3
        w[i, off] += mf[i, 12] * qdd
        w[i, off + 1] += mf[i, 13] * qdd
        w[i, off + 2] += mf[i, 14] * qdd


@njit(cache=True, error_model="numpy", inline="always")
def _add_to_parent(w, i, lam, sc):
    """``IA[lam] += X^T Ia X`` and ``pA[lam] += X^T pa`` with ``X = liMi^-1`` as a motion map,
    ``Ia`` in ``sc[0:36]`` and ``pa`` in ``sc[72:78]``. With blocks ``[[A, B], [C, D]]`` rotated
    into the parent's axes (``A' = R A R^T``, ...) and ``P = [p]x``:
    ``X^T Ia X = [[A', B' - A' P], [C' + P A', D' + P B' - (C' + P A') P]]``."""
    # rotate the four 3x3 blocks into sc[36 + 9 b:], b = 0 A, 1 B, 2 C, 3 D: X' = R (X R^T)
    for b in range(4):
        row0, col0 = 3 * (b // 2), 3 * (b % 2)
        for r in range(3):
            for k in range(3):  # T = X R^T in sc[84:93]
                s = 0.0
                for j in range(3):
                    s += sc[6 * (row0 + r) + col0 + j] * w[i, 3 * k + j]
                sc[84 + 3 * r + k] = s
        for r in range(3):
            for k in range(3):
                s = 0.0
                for j in range(3):
                    s += w[i, 3 * r + j] * sc[84 + 3 * j + k]
                sc[36 + 9 * b + 3 * r + k] = s
    px, py, pz = w[i, 9], w[i, 10], w[i, 11]
    A, B, C, D = 36, 45, 54, 63
    for r in range(3):
        for k in range(3):
            # (A' P)[r, k] and (P A')[r, k], (P B')[r, k]; P = [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]
            ap = _times_cross_right(sc, A, r, k, px, py, pz)
            pa_ = _cross_times_left(sc, A, r, k, px, py, pz)
            pb = _cross_times_left(sc, B, r, k, px, py, pz)
            w[lam, _IA + 6 * r + k] += sc[A + 3 * r + k]
            w[lam, _IA + 6 * r + 3 + k] += sc[B + 3 * r + k] - ap
            w[lam, _IA + 6 * (3 + r) + k] += sc[C + 3 * r + k] + pa_
            sc[D + 3 * r + k] += pb  # D' + P B', the rest below
    # E = C' + P A' (needed times P on the right): (E P)[r, k]
    for r in range(3):
        e0 = sc[C + 3 * r] + _cross_times_left(sc, A, r, 0, px, py, pz)
        e1 = sc[C + 3 * r + 1] + _cross_times_left(sc, A, r, 1, px, py, pz)
        e2 = sc[C + 3 * r + 2] + _cross_times_left(sc, A, r, 2, px, py, pz)
        # (E P)[r, :] = (e1 pz - e2 py, -e0 pz + e2 px, e0 py - e1 px)
        w[lam, _IA + 6 * (3 + r) + 3] += sc[D + 3 * r] - (e1 * pz - e2 * py)
        w[lam, _IA + 6 * (3 + r) + 4] += sc[D + 3 * r + 1] - (-e0 * pz + e2 * px)
        w[lam, _IA + 6 * (3 + r) + 5] += sc[D + 3 * r + 2] - (e0 * py - e1 * px)
    # pA[lam] += (R pa_f, p x (R pa_f) + R pa_n)
    f0, f1, f2, n0, n1, n2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for j in range(3):
        f0 += w[i, j] * sc[72 + j]
        f1 += w[i, 3 + j] * sc[72 + j]
        f2 += w[i, 6 + j] * sc[72 + j]
        n0 += w[i, j] * sc[75 + j]
        n1 += w[i, 3 + j] * sc[75 + j]
        n2 += w[i, 6 + j] * sc[75 + j]
    w[lam, _PA] += f0
    w[lam, _PA + 1] += f1
    w[lam, _PA + 2] += f2
    w[lam, _PA + 3] += py * f2 - pz * f1 + n0
    w[lam, _PA + 4] += pz * f0 - px * f2 + n1
    w[lam, _PA + 5] += px * f1 - py * f0 + n2


@njit(cache=True, error_model="numpy", inline="always")
def _times_cross_right(sc, block, r, k, px, py, pz):
    """``(X P)[r, k]`` for the 3x3 block at ``sc[block:]`` and ``P = [p]x``."""
    x0, x1, x2 = sc[block + 3 * r], sc[block + 3 * r + 1], sc[block + 3 * r + 2]
    if k == 0:
        return x1 * pz - x2 * py
    if k == 1:
        return -x0 * pz + x2 * px
    return x0 * py - x1 * px


@njit(cache=True, error_model="numpy", inline="always")
def _cross_times_left(sc, block, r, k, px, py, pz):
    """``(P X)[r, k]`` for the 3x3 block at ``sc[block:]`` and ``P = [p]x``."""
    c0, c1, c2 = sc[block + k], sc[block + 3 + k], sc[block + 6 + k]
    if r == 0:
        return -pz * c1 + py * c2
    if r == 1:
        return pz * c0 - px * c2
    return -py * c0 + px * c1


@njit(cache=True, error_model="numpy", inline="always")
def integrate_configuration(kinds, idx_q, q, dq, out):
    """``out = q (+) dq`` (Pinocchio's ``integrate``): ``q + dq`` for 1-DoF joints; a continuous
    joint's ``(cos, sin)`` turned by ``dq``, then first-order renormalised as Pinocchio does."""
    for i in range(1, kinds.shape[0]):
        iq, d = idx_q[i], dq[i - 1]
        if kinds[i] == 2:
            c, s = math.cos(d), math.sin(d)
            a, b = c * q[iq] - s * q[iq + 1], s * q[iq] + c * q[iq + 1]
            scale = 0.5 * (3.0 - (a * a + b * b))
            out[iq], out[iq + 1] = a * scale, b * scale
        else:
            out[iq] = q[iq] + d


@njit(cache=True, error_model="numpy")
def integrate_chain(model_int, model_float, work, scratch, q, v, tau, dt, rk4, q_out, v_out):
    """One step of ``dt`` [s] under ``tau``: RK4 (``rk4``) or semi-implicit Euler, as
    :func:`collidability.engines.integration.integrate_step` (configuration increments by
    :func:`integrate_configuration`, Pinocchio's ``integrate``)."""
    nv = v.shape[0]
    kinds, idx_q = model_int[1], model_int[2]
    base = _STAGES
    k1 = scratch[base: base + nv]
    k2 = scratch[base + nv: base + 2 * nv]
    k3 = scratch[base + 2 * nv: base + 3 * nv]
    k4 = scratch[base + 3 * nv: base + 4 * nv]
    qs = scratch[base + 4 * nv: base + 4 * nv + q.shape[0]]
    vs = scratch[base + 6 * nv: base + 7 * nv]
    v2 = scratch[base + 7 * nv: base + 8 * nv]
    dq = scratch[base + 8 * nv: base + 9 * nv]
    aba(model_int, model_float, work, scratch, q, v, tau, k1)
    if not rk4:
        for j in range(nv):
            v_out[j] = v[j] + dt * k1[j]
            dq[j] = dt * v_out[j]
        integrate_configuration(kinds, idx_q, q, dq, q_out)
        return
    half = 0.5 * dt
    for j in range(nv):  # stage 2 at (q (+) h/2 v, v2 = v + h/2 k1)
        dq[j] = half * v[j]
        vs[j] = v[j] + half * k1[j]
    integrate_configuration(kinds, idx_q, q, dq, qs)
    aba(model_int, model_float, work, scratch, qs, vs, tau, k2)
    for j in range(nv):  # stage 3 at (q (+) h/2 v2, v3 = v + h/2 k2); keep v2
        dq[j] = half * vs[j]
        v2[j] = vs[j]
        vs[j] = v[j] + half * k2[j]
    integrate_configuration(kinds, idx_q, q, dq, qs)
    aba(model_int, model_float, work, scratch, qs, vs, tau, k3)
    for j in range(nv):  # stage 4 at (q (+) h v3, v4 = v + h k3); keep v3 in v_out
        dq[j] = dt * vs[j]
        v_out[j] = vs[j]
        vs[j] = v[j] + dt * k3[j]
    integrate_configuration(kinds, idx_q, q, dq, qs)
    aba(model_int, model_float, work, scratch, qs, vs, tau, k4)
    sixth = dt / 6.0
    for j in range(nv):
        v3, v4 = v_out[j], vs[j]
        dq[j] = sixth * (v[j] + v4 + 2.0 * (v2[j] + v3))
        v_out[j] = v[j] + sixth * (k1[j] + k4[j] + 2.0 * (k2[j] + k3[j]))
    integrate_configuration(kinds, idx_q, q, dq, q_out)


@njit(cache=True, error_model="numpy", inline="always")
def _identity_pose(out, off):
    for r in range(16):
        out[off + r] = 1.0 if r % 5 == 0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _world_pose(parents, w, i, out, o_pose):
    """``oMi = oM_lam liMi`` into ``out[o_pose + 16 i:]`` (homogeneous), ``liMi`` from ``w[i]``."""
    b, a = o_pose + 16 * i, o_pose + 16 * parents[i]
    for r in range(3):
        for k in range(3):
            out[b + 4 * r + k] = (out[a + 4 * r] * w[i, k] + out[a + 4 * r + 1] * w[i, 3 + k]
                                  + out[a + 4 * r + 2] * w[i, 6 + k])
        out[b + 4 * r + 3] = out[a + 4 * r + 3] + (out[a + 4 * r] * w[i, 9] + out[a + 4 * r + 1] * w[i, 10]
                                                   + out[a + 4 * r + 2] * w[i, 11])
    out[b + 12], out[b + 13], out[b + 14], out[b + 15] = 0.0, 0.0, 0.0, 1.0


@njit(cache=True, error_model="numpy")
def joint_placements(model_int, model_float, work, q, poses):
    """The joints' WORLD placements ``oMi`` at ``q`` into ``poses`` (njoints, 4, 4), and nothing else
    (forward kinematics: :func:`state_terms`'s first pass without the velocities)."""
    n = model_int.shape[1]
    parents, kinds, idx_q = model_int[0], model_int[1], model_int[2]
    flat = poses.reshape(-1)
    _identity_pose(flat, 0)
    for i in range(1, n):
        _joint_transform(kinds[i], model_float, i, q, idx_q[i], work)
        _world_pose(parents, work, i, flat, 0)


@njit(cache=True)
def state_offsets(n, nv):
    """Where :func:`state_terms` writes each output in its flat ``out`` array: joint poses (n, 4, 4),
    M (nv, nv), N (nv,), J and dJ (6, nv), the frame's pose (4, 4), its Jacobian (6, nv) and drift (6,)."""
    poses = 0
    M = poses + 16 * n
    N = M + nv * nv
    J = N + nv
    dJ = J + 6 * nv
    frame_pose = dJ + 6 * nv
    frame_J = frame_pose + 16
    frame_drift = frame_J + 6 * nv
    return poses, M, N, J, dJ, frame_pose, frame_J, frame_drift, frame_drift + 6


@njit(cache=True, error_model="numpy")
def state_terms(model_int, model_float, work, scratch, q, v, frame, out):
    """Everything :class:`collidability.state.RobotState` reads at (q, v), in one pass.

    Into ``out`` (:func:`state_offsets`): the joints' WORLD placements ``oMi`` (homogeneous);
    ``M`` (CRBA, Eq. 40); ``N = C v + G`` (RNEA with qddot = 0); Pinocchio's WORLD-frame joint
    Jacobian ``data.J`` (the spatial velocity at the world origin per DoF) and its time variation
    ``data.dJ`` (``dJ_k = v_k^world x J_k``); and for the frame ``frame = (parent joint, R (9),
    p (3))`` its WORLD pose, its LOCAL_WORLD_ALIGNED Jacobian and drift ``Jdot v`` (Eq. 35).
    """
    n = model_int.shape[1]
    nv = v.shape[0]
    parents, kinds, idx_q = model_int[0], model_int[1], model_int[2]
    mf, w, sc = model_float, work, scratch
    o_pose, o_M, o_N, o_J, o_dJ, o_fpose, o_fJ, o_fd, _ = state_offsets(n, nv)
    _identity_pose(out, o_pose)
    for i in range(1, n):
        _forward_pass(parents, kinds, idx_q, mf, w, sc, q, v, i)
        _world_pose(parents, w, i, out, o_pose)
    # N: accelerations with qddot = 0 from the universe's upward g, forces f_i = I a_i + pA_i (in U)
    for k in range(3):
        sc[78 + k] = -mf[0, k]
        sc[81 + k] = 0.0
    for i in range(1, n):
        if parents[i] == 0:
            _motion_to_child(w, i, sc, 78, w[i], _ACC)
        else:
            _motion_to_child(w, i, w[parents[i]], _ACC, w[i], _ACC)
        for r in range(6):
            w[i, _ACC + r] += w[i, _BIAS + r]
        for r in range(6):
            f = w[i, _PA + r]
            for k in range(6):
                f += mf[i, 15 + 6 * r + k] * w[i, _ACC + k]
            w[i, _U + r] = f
    for i in range(n - 1, 0, -1):
        off = _U if kinds[i] == 1 else _U + 3
        out[o_N + i - 1] = w[i, off] * mf[i, 12] + w[i, off + 1] * mf[i, 13] + w[i, off + 2] * mf[i, 14]
        lam = parents[i]
        if lam > 0:
            _force_to_parent(w, i, w[i], _U, w[lam], _U, True)
    # M: composite inertias (IA holds I_i), then each column walked up to the root
    for i in range(n - 1, 0, -1):
        lam = parents[i]
        if lam == 0:
            continue
        for r in range(36):
            sc[r] = w[i, _IA + r]
        for r in range(6):
            sc[72 + r] = 0.0
        _add_to_parent(w, i, lam, sc)
    for i in range(1, n):
        off = 0 if kinds[i] == 1 else 3
        for r in range(6):
            sc[84 + r] = (w[i, _IA + 6 * r + off] * mf[i, 12] + w[i, _IA + 6 * r + off + 1] * mf[i, 13]
                          + w[i, _IA + 6 * r + off + 2] * mf[i, 14])
        out[o_M + (i - 1) * nv + i - 1] = sc[84 + off] * mf[i, 12] + sc[85 + off] * mf[i, 13] + sc[86 + off] * mf[i, 14]
        j = i
        while parents[j] > 0:
            _force_to_parent(w, j, sc, 84, sc, 84, False)
            j = parents[j]
            offj = 0 if kinds[j] == 1 else 3
            value = sc[84 + offj] * mf[j, 12] + sc[85 + offj] * mf[j, 13] + sc[86 + offj] * mf[j, 14]
            out[o_M + (i - 1) * nv + j - 1] = value
            out[o_M + (j - 1) * nv + i - 1] = value
    # data.J and the joints' WORLD velocities at the origin (in ACC), then data.dJ
    for i in range(1, n):
        dof, b = i - 1, o_pose + 16 * i
        ax = out[b] * mf[i, 12] + out[b + 1] * mf[i, 13] + out[b + 2] * mf[i, 14]
        ay = out[b + 4] * mf[i, 12] + out[b + 5] * mf[i, 13] + out[b + 6] * mf[i, 14]
        az = out[b + 8] * mf[i, 12] + out[b + 9] * mf[i, 13] + out[b + 10] * mf[i, 14]
        if kinds[i] == 1:
            col = (ax, ay, az, 0.0, 0.0, 0.0)
        else:
            px, py, pz = out[b + 3], out[b + 7], out[b + 11]
            col = (py * az - pz * ay, pz * ax - px * az, px * ay - py * ax, ax, ay, az)
        for r in range(6):
            out[o_J + r * nv + dof] = col[r]
            w[i, _ACC + r] = (w[parents[i], _ACC + r] if parents[i] > 0 else 0.0) + col[r] * v[dof]
    for i in range(1, n):
        dof = i - 1
        vx, vy, vz, wx, wy, wz = w[i, _ACC], w[i, _ACC + 1], w[i, _ACC + 2], w[i, _ACC + 3], w[i, _ACC + 4], w[i, _ACC + 5]
        jx, jy, jz = out[o_J + dof], out[o_J + nv + dof], out[o_J + 2 * nv + dof]
        kx, ky, kz = out[o_J + 3 * nv + dof], out[o_J + 4 * nv + dof], out[o_J + 5 * nv + dof]
        out[o_dJ + dof] = wy * jz - wz * jy + vy * kz - vz * ky
        out[o_dJ + nv + dof] = wz * jx - wx * jz + vz * kx - vx * kz
        out[o_dJ + 2 * nv + dof] = wx * jy - wy * jx + vx * ky - vy * kx
        out[o_dJ + 3 * nv + dof] = wy * kz - wz * ky
        out[o_dJ + 4 * nv + dof] = wz * kx - wx * kz
        out[o_dJ + 5 * nv + dof] = wx * ky - wy * kx
    # the frame: pose, LOCAL_WORLD_ALIGNED Jacobian and drift on the DoFs that support it
    pj = int(frame[0])
    a = o_pose + 16 * pj
    for r in range(3):
        for k in range(3):
            out[o_fpose + 4 * r + k] = (out[a + 4 * r] * frame[1 + k] + out[a + 4 * r + 1] * frame[4 + k]
                                        + out[a + 4 * r + 2] * frame[7 + k])
        out[o_fpose + 4 * r + 3] = out[a + 4 * r + 3] + (out[a + 4 * r] * frame[10] + out[a + 4 * r + 1] * frame[11]
                                                         + out[a + 4 * r + 2] * frame[12])
    out[o_fpose + 12], out[o_fpose + 13], out[o_fpose + 14], out[o_fpose + 15] = 0.0, 0.0, 0.0, 1.0
    fx, fy, fz = out[o_fpose + 3], out[o_fpose + 7], out[o_fpose + 11]
    for k in range(nv):
        sc[_STAGES + k] = 0.0
    j = pj
    while j > 0:
        sc[_STAGES + j - 1] = 1.0
        j = parents[j]
    pdx = pdy = pdz = 0.0
    for k in range(nv):
        support = sc[_STAGES + k]
        jx, jy, jz = out[o_J + k], out[o_J + nv + k], out[o_J + 2 * nv + k]
        kx, ky, kz = out[o_J + 3 * nv + k], out[o_J + 4 * nv + k], out[o_J + 5 * nv + k]
        lin = (jx + ky * fz - kz * fy, jy + kz * fx - kx * fz, jz + kx * fy - ky * fx)
        for r in range(3):
            out[o_fJ + r * nv + k] = support * lin[r]
        out[o_fJ + 3 * nv + k] = support * kx
        out[o_fJ + 4 * nv + k] = support * ky
        out[o_fJ + 5 * nv + k] = support * kz
        pdx += support * lin[0] * v[k]
        pdy += support * lin[1] * v[k]
        pdz += support * lin[2] * v[k]
    for r in range(6):
        out[o_fd + r] = 0.0
    for k in range(nv):
        if sc[_STAGES + k] == 0.0:
            continue
        vk = v[k]
        dx, dy, dz = out[o_dJ + k], out[o_dJ + nv + k], out[o_dJ + 2 * nv + k]
        ex, ey, ez = out[o_dJ + 3 * nv + k], out[o_dJ + 4 * nv + k], out[o_dJ + 5 * nv + k]
        kx, ky, kz = out[o_J + 3 * nv + k], out[o_J + 4 * nv + k], out[o_J + 5 * nv + k]
        # d/dt (J_lin + J_ang x p) = dJ_lin + dJ_ang x p + J_ang x pdot
        out[o_fd] += (dx + ey * fz - ez * fy + ky * pdz - kz * pdy) * vk
        out[o_fd + 1] += (dy + ez * fx - ex * fz + kz * pdx - kx * pdz) * vk
        out[o_fd + 2] += (dz + ex * fy - ey * fx + kx * pdy - ky * pdx) * vk
        out[o_fd + 3] += ex * vk
        out[o_fd + 4] += ey * vk
        out[o_fd + 5] += ez * vk


@njit(cache=True, error_model="numpy", inline="always")
def _force_to_parent(w, i, f, f_off, out, out_off, accumulate):
    """A force ``f[f_off:+6]`` in joint ``i``'s frame, in its parent's: ``(R f, p x (R f) + R n)``
    with ``liMi = (R, p)``; added to ``out[out_off:+6]`` when ``accumulate``, else written there."""
    f0 = w[i, 0] * f[f_off] + w[i, 1] * f[f_off + 1] + w[i, 2] * f[f_off + 2]
    f1 = w[i, 3] * f[f_off] + w[i, 4] * f[f_off + 1] + w[i, 5] * f[f_off + 2]
    f2 = w[i, 6] * f[f_off] + w[i, 7] * f[f_off + 1] + w[i, 8] * f[f_off + 2]
    n0 = w[i, 0] * f[f_off + 3] + w[i, 1] * f[f_off + 4] + w[i, 2] * f[f_off + 5]
    n1 = w[i, 3] * f[f_off + 3] + w[i, 4] * f[f_off + 4] + w[i, 5] * f[f_off + 5]
    n2 = w[i, 6] * f[f_off + 3] + w[i, 7] * f[f_off + 4] + w[i, 8] * f[f_off + 5]
    px, py, pz = w[i, 9], w[i, 10], w[i, 11]
    result = (f0, f1, f2, py * f2 - pz * f1 + n0, pz * f0 - px * f2 + n1, px * f1 - py * f0 + n2)
    for r in range(6):
        if accumulate:
            out[out_off + r] += result[r]
        else:
            out[out_off + r] = result[r]
