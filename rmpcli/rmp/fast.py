"""Fast pure-numpy evaluation of a compiled policy: q̈ = RMPflow(q, q̇) without torch.

:class:`FastPolicy` re-implements ``Policy.tree.evaluate(q, qd)`` (:mod:`rmpcli.rmp.tree`) for
the trees :func:`rmpcli.policy.build_policy` compiles, with far fewer, larger array operations:
every parameter is extracted once (:meth:`FastPolicy.from_policy`), leaves of one kind are
stacked and evaluated together, and every leaf is pulled straight back to the root as "rows"
A (√metric × task Jacobian, so M_root = Σ A Aᵀ) plus its force Jᵀ(f − M J̇q̇).

Accuracy (float64): the root force and metric agree with the torch path to ~1e-13 relative; the
resolved q̈ = M⁻¹f then agrees to ~cond(M)·eps·|q̈| (well below 1e-6 rad/s² unless the metric is
ill-conditioned, near joint limits and contacts, where the torch path's own Cholesky solve is
only that accurate). float32 (``dtype=np.float32``): ~1e-6 relative typically, up to ~1e-4 at
contact; use it only where M is well-conditioned.

Frames and units (as in :mod:`rmpcli.policy` and :mod:`rmpcli.robots.panda`)
--------------------------------------------------------------------------
- Joint space: ``q`` (B, 7) rad, ``qd`` (B, 7) rad/s; the result ``qdd`` (B, 7) rad/s²; the
  root RMP f (B, 7), M (B, 7, 7).
- Base frame ``panda_link0``, metres. Points (control points and collision-sphere centres) are
  fixed offsets in their link frames. Internally positions are (3, P, B) m, Jacobians
  (3, P, 7, B) m/rad, J̇q̇ (3, P, B) m/s²: components first, batch last (see "Layout" below).
- An object pose is T_base_object (4, 4) or (B, 4, 4); learned leaves and object-frame goal
  attractors live in the object frame shifted by their ``goal_shift`` (m).

Supported leaves: ``learned`` (Cholesky-MLP metric of any depth, or identity metric),
``goal_attractor`` (base or object frame), ``joint_limit``, ``damping``, ``velocity_cap`` and
``collision`` against sphere, box, cylinder and capsule obstacles (one leaf for all collision
spheres, rows b·K + i, as policy.py builds it). Anything else makes :meth:`FastPolicy.from_policy`
raise ``NotImplementedError`` naming the leaf.

Kinematics: the 7 arm joints form a serial chain of revolute joints about the z axis of their
child frames (checked at build time, and the result cross-checked against
``PandaModel.forward``). With F_j the pose of joint j's child frame,

    F_j = F_{j−1} · S_j · Rz(q_j),

where S_j (4, 4) is the static transform from the previous arm frame (URDF joint origins, fixed
joints and the prismatic fingers held at ``finger_opening``; computed in float64). A point on a
link below arm joint k is x = F_k · l (l (4,) homogeneous, in F_k's frame). With a_j the z
column of F_j, o_j its origin, v_j = a_j q̇_j, ω_j = Σ_{i≤j} v_i:

    J_j = a_j × (x − o_j) (0 unless j ≤ k),   ȧ_j = ω_j × a_j,   ȯ_j = ω_j × o_j − Σ_{i≤j} v_i × o_i,
    J̇q̇ = Σ_j q̇_j [ȧ_j × (x − o_j) + a_j × (ẋ − ȯ_j)].

Speed: a few hundred numpy calls per evaluation whatever the batch, so batch 1 is bound by
numpy's per-call overhead and large batches by arithmetic. Keep BLAS single-threaded
(``OPENBLAS_NUM_THREADS=1`` or threadpoolctl): the learned metrics' small matrix products get
much slower with BLAS threads on a busy machine.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["FastPolicy", "resolve"]

# Layout ("structure of arrays"): vectors keep their 3 components FIRST and the batch LAST,
# e.g. positions (3, P, B), Jacobians (3, P, 7, B), so that every component is a contiguous
# plane and numpy's loops run over whole planes; only the learned leaves' networks work on
# (leaf, row, feature) blocks of at most ``FastPolicy.chunk`` rows.

# lower-triangular 3×3 factor from the metric network's 6 outputs: diag (0, 1, 2), then
# L10, L20, L21 (torch.tril_indices(3, 3, -1)); _PLACE (6, 9) puts them into a flat 3×3
_TRIL = [(0, 0), (1, 1), (2, 2), (1, 0), (2, 0), (2, 1)]
_PLACE = np.zeros((6, 9))
for _o, (_i, _j) in enumerate(_TRIL):
    _PLACE[_o, 3 * _i + _j] = 1.0
_sum = np.add.reduce  # ndarray.sum without its Python wrapper


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u × v for vectors with their 3 components on axis 0, broadcasting over the rest."""
    shape = u.shape if u.shape == v.shape else np.broadcast_shapes(u.shape, v.shape)
    out = np.empty(shape, dtype=u.dtype)
    np.multiply(u[1], v[2], out=out[0])
    out[0] -= u[2] * v[1]
    np.multiply(u[2], v[0], out=out[1])
    out[1] -= u[0] * v[2]
    np.multiply(u[0], v[1], out=out[2])
    out[2] -= u[1] * v[0]
    return out


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Σ_k u_k v_k over the component axis 0 (vectors (3, …)), broadcasting -> (…)."""
    return _sum(u * v, 0)


# ---------------------------------------------------------------------------------------------
# resolve


def resolve(f: np.ndarray, M: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """a = M^† f, (B, n), per batch element; numpy twin of :func:`rmpcli.rmp.core.resolve`.

    ``f`` (B, n), ``M`` (B, n, n) symmetric positive semi-definite. Elements whose metric
    factors (Cholesky) with smallest pivot L_ii² above ``tol`` × the largest, ``tol =
    max(rcond, n·eps(dtype))``, are solved directly (batched LAPACK); the others fall back to the
    Moore–Penrose pseudo-inverse with the same relative cutoff (minimum-norm least squares);
    elements with non-finite f or M give NaN rows.
    """
    n = M.shape[-1]
    tol = max(float(rcond), n * float(np.finfo(M.dtype).eps))
    try:
        low = np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        return _resolve_mixed(f, M, tol)
    piv = np.diagonal(low, axis1=-2, axis2=-1) ** 2
    if bool((piv.min(-1) > tol * piv.max(-1)).all()):
        return np.linalg.solve(M, f[..., None])[..., 0]
    return _resolve_mixed(f, M, tol)


def _resolve_mixed(f: np.ndarray, M: np.ndarray, tol: float) -> np.ndarray:
    """Slow path of :func:`resolve` (some metric is singular, not positive definite or not finite)."""
    out = np.full_like(f, np.nan)
    finite = np.isfinite(M).all((-1, -2)) & np.isfinite(f).all(-1)
    good = np.zeros(len(f), dtype=bool)
    idx = np.flatnonzero(finite)
    if len(idx):
        Mi = M[idx]
        # screen with the eigenvalues so that the batched Cholesky does not fail as a whole
        ev = np.linalg.eigvalsh(Mi)
        cand = idx[ev[:, 0] > 0]
        lows: list[np.ndarray] = []
        ok: list[np.ndarray] = []
        try:
            if len(cand):
                lows, ok = [np.linalg.cholesky(M[cand])], [cand]
        except np.linalg.LinAlgError:  # borderline elements: one at a time
            for i in cand:
                try:
                    lows.append(np.linalg.cholesky(M[i])[None])
                    ok.append(np.array([i]))
                except np.linalg.LinAlgError:
                    pass
        for low, ii in zip(lows, ok, strict=True):
            piv = np.diagonal(low, axis1=-2, axis2=-1) ** 2
            good[ii[piv.min(-1) > tol * piv.max(-1)]] = True
    if good.any():
        out[good] = np.linalg.solve(M[good], f[good][..., None])[..., 0]
    bad = finite & ~good
    if bad.any():
        out[bad] = (np.linalg.pinv(M[bad], rcond=tol, hermitian=True) @ f[bad][..., None])[..., 0]
    return out


# ---------------------------------------------------------------------------------------------
# kinematics


def _origin4(origin: Any) -> np.ndarray:
    """4×4 float64 transform of a URDF <origin rpy xyz> (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    out = np.eye(4)
    if origin is None:
        return out
    r, p, y = (float(v) for v in (origin.rpy if origin.rpy is not None else (0.0, 0.0, 0.0)))
    xyz = origin.xyz if origin.xyz is not None else (0.0, 0.0, 0.0)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    out[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                   [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                   [-sp, cp * sr, cp * cr]]
    out[:3, 3] = [float(v) for v in xyz]
    return out


def _parse_urdf(text: str) -> Any:
    from pytorch_kinematics.urdf_parser_py import urdf as pk_urdf
    from pytorch_kinematics.urdf_parser_py.xml_reflection import core as xml_core

    saved = xml_core.on_error
    xml_core.on_error = lambda message: None  # the Panda URDF has tags the parser does not know
    try:
        return pk_urdf.URDF.from_xml_string(text)
    finally:
        xml_core.on_error = saved


@dataclass
class _PointSel:
    """Precomputed data of the P points one plan needs (indices into the model's points).

    ``frame`` (P,) index into the stacked frames [base, F_0..F_6]; ``local`` (P, 4) the
    homogeneous point in that frame (m); ``mask`` (P, 7) 1 where the arm joint moves the point.
    """

    model_index: list[int]
    frame: np.ndarray
    local: np.ndarray
    mask: np.ndarray


class _Chain:
    """Serial revolute-z chain of the Panda arm, parsed from ``model.urdf_text`` in float64.

    ``S`` (7, 4, 4): static transforms S_j (see module doc; S_0 includes the root link's frame);
    per model point p: ``point_frame[p]`` (deepest arm joint above it + 1, 0 = the base frame)
    and ``point_local[p]`` (4,) its homogeneous position in that frame (m).
    """

    def __init__(self, model: Any) -> None:
        robot = _parse_urdf(model.urdf_text)
        parent_of = {j.child: j for j in robot.joints}
        link_map = robot.link_map
        arm = [str(n) for n in model.joint_names]
        joints = {j.name: j for j in robot.joints}
        if len(arm) != 7:
            raise NotImplementedError(f"FastPolicy needs a 7-joint arm, the model has {len(arm)} joints")
        for name in arm:
            jt = joints[name]
            if jt.type not in ("revolute", "continuous"):
                raise NotImplementedError(f"FastPolicy: joint {name} is {jt.type}, needs revolute")
            axis = np.asarray(jt.axis if jt.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
            if not np.allclose(axis / np.linalg.norm(axis), (0.0, 0.0, 1.0), rtol=0.0, atol=1e-12):
                raise NotImplementedError(f"FastPolicy: joint {name} rotates about {axis.tolist()} in its child "
                                          "frame; only z axes (0, 0, 1) are supported")
        finger = float(model.finger_opening)
        root = robot.get_root()

        def link_origin(link: str) -> np.ndarray:
            return _origin4(getattr(link_map.get(link), "origin", None))

        def path(link: str) -> list[str]:  # links from the root down to ``link``
            out = [link]
            while out[-1] in parent_of:
                out.append(parent_of[out[-1]].parent)
            if out[-1] != root:
                raise NotImplementedError(f"FastPolicy: link {link} does not hang from the root {root}")
            return out[::-1]

        def static(link: str) -> np.ndarray:  # pytorch-kinematics: link offset @ joint offset
            if link == root:
                return link_origin(link)
            return link_origin(link) @ _origin4(parent_of[link].origin)

        def const_local(link: str) -> np.ndarray:  # a frame driven by no arm joint
            out = static(link)
            if link == root:
                return out
            jt = parent_of[link]
            if jt.type == "fixed":
                return out
            if jt.type == "prismatic":
                ax = np.asarray(jt.axis if jt.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
                tr = np.eye(4)
                tr[:3, 3] = finger * ax / np.linalg.norm(ax)
                return out @ tr
            raise NotImplementedError(f"FastPolicy: joint {jt.name} of type {jt.type} is not supported")

        children = [joints[n].child for n in arm]
        full = path(children[-1])
        pos = [full.index(c) for c in children]
        if pos != sorted(pos) or any(parent_of[full[i]].name in arm and full[i] not in children
                                     for i in range(1, len(full))):
            raise NotImplementedError("FastPolicy: the arm joints do not form a serial chain in order")
        S = np.zeros((7, 4, 4))
        start = 0
        for j, pj in enumerate(pos):
            T = np.eye(4)
            for link in full[start:pj]:
                T = T @ const_local(link)
            S[j] = T @ static(full[pj])
            start = pj + 1
        self.S = S
        self.arm = arm

        frames, locals_ = [], []
        offsets = np.asarray(model.offsets.detach().cpu().numpy(), dtype=np.float64)
        for p, link in enumerate(model.point_links):
            lp = path(str(link))
            above = [parent_of[f].name for f in lp[1:] if parent_of[f].name in arm]
            k = len(above) - 1
            if above != arm[: k + 1]:
                raise NotImplementedError(f"FastPolicy: point {model.point_names[p]} is not on the serial arm chain")
            first = 0 if k < 0 else lp.index(children[k]) + 1
            T = np.eye(4)
            for f in lp[first:]:
                T = T @ const_local(f)
            frames.append(k + 1)
            locals_.append(T @ np.r_[offsets[p], 1.0])
        self.point_frame = np.asarray(frames, dtype=np.intp)  # (P_model,)
        self.point_local = np.asarray(locals_)  # (P_model, 4)

    def select(self, points: Sequence[int], dtype: Any) -> _PointSel:
        idx = list(points)
        fr = self.point_frame[idx]
        mask = (np.arange(7)[None, :] < fr[:, None]).astype(dtype)  # joint j moves the point iff j ≤ k
        return _PointSel(idx, fr, self.point_local[idx].astype(dtype), mask)


def _fk(S3: np.ndarray, qT: np.ndarray, qdT: np.ndarray, sel: _PointSel):
    """Kinematics of the selected points, base frame, components first and batch last.

    ``S3`` (7, 3, 4) the top rows of the static transforms S_j; ``qT``, ``qdT`` (7, B) rad,
    rad/s. Returns x (3, P, B) m, ẋ (3, P, B) m/s, J (3, P, 7, B) m/rad, J̇q̇ (3, P, B) m/s².
    """
    b = qT.shape[1]
    dt = qT.dtype
    c = np.cos(qT)
    s = np.sin(qT)
    s0, s1 = S3[:, :, 0, None], S3[:, :, 1, None]  # (7, 3, 1)
    if b < 32:  # few rows: 4×4 matmuls over (B, 7, 4, 4), then viewed batch last
        cb, sb = c.T[:, :, None], s.T[:, :, None]  # (B, 7, 1)
        G4 = np.empty((b, 7, 4, 4), dtype=dt)
        G4[:, :, 3] = (0.0, 0.0, 0.0, 1.0)
        np.multiply(S3[:, :, 0], cb, out=G4[:, :, :3, 0])
        G4[:, :, :3, 0] += S3[:, :, 1] * sb
        np.multiply(S3[:, :, 1], cb, out=G4[:, :, :3, 1])
        G4[:, :, :3, 1] -= S3[:, :, 0] * sb
        G4[:, :, :3, 2:] = S3[:, :, 2:]
        F4 = np.empty((b, 8, 4, 4), dtype=dt)
        F4[:, 0] = np.eye(4, dtype=dt)
        F4[:, 1] = G4[:, 0]
        for j in range(1, 7):
            np.matmul(F4[:, j], G4[:, j], out=F4[:, j + 1])
        F = F4.transpose(1, 2, 3, 0)[:, :3]  # (8, 3, 4, B) view
    else:  # many rows: 3×4 blocks batch last (7, 3, 4, B), the inner loops run over the batch
        c, s = c[:, None, :], s[:, None, :]  # (7, 1, B)
        G = np.empty((7, 3, 4, b), dtype=dt)
        np.multiply(s0, c, out=G[:, :, 0])
        G[:, :, 0] += s1 * s
        np.multiply(s1, c, out=G[:, :, 1])
        G[:, :, 1] -= s0 * s
        G[:, :, 2:] = S3[:, :, 2:, None]
        F = np.empty((8, 3, 4, b), dtype=dt)  # [base, F_0, ..., F_6]
        F[0] = np.eye(3, 4, dtype=dt)[:, :, None]
        F[1] = G[0]
        for j in range(1, 7):
            np.einsum("ikb,kjb->ijb", F[j, :, :3], G[j], out=F[j + 1])
            F[j + 1, :, 3] += F[j, :, 3]
    a = F[1:, :, 2].transpose(1, 0, 2)  # (3, 7, B) joint axes (z of the child frames)
    o = F[1:, :, 3].transpose(1, 0, 2)  # (3, 7, B) joint origins, m
    x = np.einsum("pikb,pk->ipb", F[sel.frame], sel.local)  # (3, P, B)
    mask = sel.mask  # (P, 7)
    # J_pj = m_pj a_j × (x_p − o_j), (3, P, 7, B)
    J = _cross(a[:, None], x[:, :, None, :] - o[:, None])
    J *= mask[None, :, :, None]
    # J̇q̇_p = A_p × x_p − C_p + W_p × ẋ_p (panda.py), per-joint terms summed with the mask
    qd3 = qdT[None]  # (1, 7, B)
    v = a * qd3  # a_j q̇_j
    w = np.cumsum(v, axis=1)  # ω_j
    c1 = _cross(np.concatenate([v, w, w], 1), np.concatenate([o, o, a], 1))  # (3, 21, B)
    vo, ad = c1[:, :7], c1[:, 14:]
    od = c1[:, 7:14] - np.cumsum(vo, axis=1)  # ȯ_j
    adq = ad * qd3  # q̇_j ȧ_j
    c2 = _cross(np.concatenate([adq, v], 1), np.concatenate([o, od], 1))  # q̇ ȧ × o, q̇ a × ȯ
    per = np.concatenate([v, vo, adq, c2[:, :7] + c2[:, 7:]])  # (12, 7, B)
    n = x.shape[1]
    sums = mask @ per  # (12, P, B)
    W, Vo, A, C = sums[0:3], sums[3:6], sums[6:9], sums[9:12]
    c3 = _cross(np.concatenate([W, A], 1), np.concatenate([x, x], 1))
    xd = c3[:, :n] - Vo
    jd = c3[:, n:] - C + _cross(W, xd)
    return x, xd, J, jd


class _Pose:
    """The object pose matched to B rows: ``RT`` (3, 3) = Rᵀ and ``t`` (3, 1, 1) for one pose,
    or ``R`` (3, 3, B) and ``t`` (3, 1, B) per row (batch last)."""

    def __init__(self, R: np.ndarray, t: np.ndarray, b: int) -> None:
        bp = R.shape[0]
        self.fixed = bp == 1
        if self.fixed:
            self.RT = np.ascontiguousarray(R[0].T)
            self.t = t[0][:, None, None]
            return
        if bp != b:
            if b % bp:
                raise ValueError(f"batched object pose with {bp} rows cannot serve {b} rows")
            R, t = np.repeat(R, b // bp, 0), np.repeat(t, b // bp, 0)
        self.R = np.ascontiguousarray(R.transpose(1, 2, 0))
        self.t = np.ascontiguousarray(t.T)[:, None, :]

    def rot(self, v: np.ndarray) -> np.ndarray:
        """Rᵀ v for vectors v (3, …, B) -> (3, …, B)."""
        if self.fixed:
            return (self.RT @ v.reshape(3, -1)).reshape(v.shape)
        R = self.R.reshape(3, 3, *([1] * (v.ndim - 2)), -1)
        return _sum(R * v[:, None], 0)

    def to_object(self, x: np.ndarray) -> np.ndarray:
        """Rᵀ (x − t) for base-frame points x (3, N, B) (m) -> object frame (3, N, B)."""
        return self.rot(x - self.t)


# ---------------------------------------------------------------------------------------------
# leaf groups. Each contributes to the root RMP through "rows" (r, 7, B): M_r = Σ_rows A Aᵀ
# (A = √metric · task Jacobian), and adds J_taskᵀ (f − M J̇q̇) into f (7, B).


def _barrier(s: np.ndarray, sd: np.ndarray, p: dict) -> tuple[np.ndarray, np.ndarray]:
    """Elementwise (f, M) of :class:`rmpcli.rmp.leaves._Barrier` in clearance s, rate ṡ.

    ``p``: arrays broadcastable against ``s`` (active_distance, min_distance, weight,
    gain_da = gain·active_distance, damping, epsilon, v2 = switch_velocity²)."""
    sc = np.maximum(s, p["min_distance"])
    inv = p["active_distance"] / sc
    h = inv - 1.0
    np.maximum(h, 0.0, out=h)  # h = max(0, d_a/s − 1)
    dh = (inv / sc) * (h > 0)  # D = −h'(s) ≥ 0
    h += dh * (sc - s)  # linear continuation below min_distance
    n2 = np.minimum(sd, 0.0)
    n2 *= n2  # ṡ² while approaching, else 0
    v2 = p["v2"]
    den = 1.0 / (n2 + v2)
    sig = n2 * den  # σ(ṡ)
    M = sig * den
    M *= v2  # ½ ṡ σ'(ṡ)
    sig += p["epsilon"]  # u = ε + σ
    M += sig
    wh = p["weight"] * h
    M *= wh * h  # weight·h²·(u + ½ ṡ σ')
    # f = −Φ' − damping·G·ṡ − ½ ∂G/∂s ṡ² = h·[gain·d_a·D + weight·u·ṡ·(D·ṡ − damping·h)]
    f = dh * sd
    f -= p["damping"] * h
    f *= sd
    f *= sig
    f *= p["weight"]
    f += p["gain_da"] * dh
    f *= h
    return f, M


def _barrier_params(leaves: list, shape: tuple[int, ...], dtype: Any) -> dict:
    """Barrier parameters of ``leaves`` stacked to ``shape`` (leading axis = leaf); gain_da = gain·d_a."""
    def arr(vals):
        return np.asarray(vals, dtype=np.float64).reshape(shape).astype(dtype)

    return {"active_distance": arr([lf.active_distance for lf in leaves]),
            "min_distance": arr([lf.min_distance for lf in leaves]),
            "weight": arr([lf.weight for lf in leaves]),
            "gain_da": arr([lf.gain * lf.active_distance for lf in leaves]),
            "damping": arr([lf.damping for lf in leaves]), "epsilon": arr([lf.epsilon for lf in leaves]),
            "v2": arr([lf.switch_velocity**2 for lf in leaves])}


class _JointGroup:
    """Joint-space leaves on the identity map, all diagonal: joint limits, damping, velocity caps.

    ``bounds`` (L, 2, 7, 1) rad [lower; upper] with ``sign`` (2, 1, 1) = [+1, −1] (clearances
    s = ±(q − bound)); damping sums Σ weight, Σ gain·weight (1/s); caps ``cap_lim`` (L, 7, 1) rad/s.
    """

    def __init__(self, limits: list, dampings: list, caps: list, dtype: Any) -> None:
        self.n_lim = len(limits)
        if limits:
            lo = np.stack([np.broadcast_to(lf.lower.numpy(), (7,)) for lf in limits])
            hi = np.stack([np.broadcast_to(lf.upper.numpy(), (7,)) for lf in limits])
            self.bounds = np.stack([lo, hi], 1)[..., None].astype(dtype)  # (L, 2, 7, 1)
            self.sign = np.array([1.0, -1.0], dtype=dtype).reshape(2, 1, 1)
            self.lim = _barrier_params(limits, (len(limits), 1, 1, 1), dtype)
        self.any_damp = bool(dampings)
        self.damp_w = dtype(sum(lf.weight for lf in dampings))
        self.damp_gw = dtype(sum(lf.gain * lf.weight for lf in dampings))
        self.n_cap = len(caps)
        if caps:
            self.cap_lim = np.stack([np.broadcast_to(lf.limit.numpy(), (7,)) for lf in caps])[..., None].astype(dtype)
            self.cap_wg = np.asarray([lf.weight * lf.gain for lf in caps]).reshape(-1, 1, 1).astype(dtype)
            self.cap_floor = np.asarray([1.0 - lf.max_ratio**2 for lf in caps]).reshape(-1, 1, 1).astype(dtype)
            self.cap_w = dtype(sum(lf.weight for lf in caps))

    def add(self, qT: np.ndarray, qdT: np.ndarray, f: np.ndarray, mdiag: np.ndarray) -> None:
        """Add into f (7, B) and the metric's diagonal mdiag (7, B); qT, qdT (7, B)."""
        if self.n_lim:
            sg = self.sign
            fl, ml = _barrier(sg * (qT - self.bounds), sg * qdT, self.lim)  # (L, 2, 7, B)
            fl *= sg
            f += _sum(fl, (0, 1))
            mdiag += _sum(ml, (0, 1))
        if self.any_damp:
            f -= self.damp_gw * qdT
            mdiag += self.damp_w
        if self.n_cap:
            z2 = qdT / self.cap_lim
            z2 *= z2  # (L, 7, B)
            bb = z2 / np.maximum(1.0 - z2, self.cap_floor)
            f -= _sum(self.cap_wg * bb, 0) * qdT
            mdiag += self.cap_w


class _LearnedGroup:
    """Learned leaves with the same number of centres T and metric architecture, stacked.

    Arrays (leading axis G = leaf): ``C1`` (G, T, 4) centres ζ minus their mean ``ref`` (G, 1, 3)
    with a column of ones (m); ``C1b`` (G, T, 8) = [C1, φ0·C1] (φ0 the biases, m); ``Caug``
    (2, G, 5, T) = [A, −A/2σ²] with A = [−2ζᵀ; |ζ|²; 1]; ``tilt`` (G, 1, 3); ``shift`` (3, G, 1)
    goal shift (m, object frame); gain (G, 1, 1) m/s², damp (G, 1, 1) 1/s; metric input
    normalisation ``m_shift`` (G, 1, 3), ``m_iscale``, ``clamp`` (G, 1, 1), layers ``WT[i]``
    (G, in, out), ``W[i]`` (G, out, in), ``bT[i]`` (G, 1, out). Rows: 3 per leaf (Lᵀ J, or J for
    the identity metric).
    """

    def __init__(self, leaves: list, shifts: list[np.ndarray], dtype: Any) -> None:
        dt = dtype
        pots = [lf.potential for lf in leaves]
        C = np.stack([p.centers.detach().cpu().numpy().astype(np.float64) for p in pots])  # (G, T, 3)
        ref = C.mean(1)
        Cc = C - ref[:, None]
        self.n_rows = 3 * len(leaves)
        self.ref = ref[:, None, :].astype(dt)
        C1 = np.concatenate([Cc, np.ones(C.shape[:2] + (1,))], -1)  # (G, T, 4)
        bias = np.stack([p.biases.detach().cpu().numpy().astype(np.float64) for p in pots])  # (G, T)
        sig = np.asarray([p.sigma for p in pots]).reshape(-1, 1, 1)
        eta = np.asarray([p.eta for p in pots]).reshape(-1, 1, 1)
        self.C1 = C1.astype(dt)
        self.C1b = np.concatenate([C1, bias[..., None] * C1], -1).astype(dt)  # (G, T, 8)
        aug = np.concatenate([-2.0 * Cc.transpose(0, 2, 1), (Cc * Cc).sum(-1)[:, None, :],
                              np.ones((len(pots), 1, C.shape[1]))], 1)  # (G, 5, T)
        self.Caug = np.stack([aug, aug * (-0.5 / sig**2)]).astype(dt)  # (2, G, 5, T)
        self.tilt = np.stack([p.tilt.detach().cpu().numpy() for p in pots])[:, None, :].astype(dt)
        self.inv_s2 = (1.0 / sig**2).astype(dt)
        self.m2eta = (-2.0 * eta).astype(dt)
        self.inv_eta = (1.0 / eta).astype(dt)
        self.tiny = dt(1e-300 if dt == np.float64 else 1e-30)  # as Potential._terms
        self.lg_floor = dt(-600.0 if dt == np.float64 else -60.0)
        self.gain = np.asarray([lf.gain for lf in leaves]).reshape(-1, 1, 1).astype(dt)  # m/s²
        self.damp = np.asarray([lf.damping for lf in leaves]).reshape(-1, 1, 1).astype(dt)  # 1/s
        self.shift = np.stack(shifts).T[:, :, None].astype(dt)  # (3, G, 1)
        mets = [lf.metric for lf in leaves]
        self.has_metric = mets[0] is not None
        if self.has_metric:
            scale = np.asarray([float(m.scale) for m in mets]).reshape(-1, 1, 1)
            self.m_shift = np.stack([m.shift.detach().cpu().numpy() for m in mets])[:, None, :].astype(dt)
            self.m_iscale = (1.0 / scale).astype(dt)
            self.clamp = np.asarray([m.input_clamp for m in mets]).reshape(-1, 1, 1).astype(dt)
            n_layers = len(mets[0].layers)
            W = [np.stack([m.layers[i].weight.detach().cpu().numpy().astype(np.float64) for m in mets])
                 for i in range(n_layers)]  # (G, out, in)
            bb = [np.stack([m.layers[i].bias.detach().cpu().numpy().astype(np.float64) for m in mets])
                  for i in range(n_layers)]
            self.W = [w.astype(dt) for w in W]
            self.WT = [w.transpose(0, 2, 1).copy().astype(dt) for w in W]
            self.bT = [b_[:, None, :].astype(dt) for b_ in bb]
            eps = np.asarray([m.eps for m in mets]).reshape(-1, 1, 1)
            self.E9 = (eps * np.eye(3).reshape(1, 1, 9)).astype(dt)  # (G, 1, 9)
            self.place = _PLACE.astype(dt)  # (6, 9)
            self.take = _PLACE.T.copy().astype(dt)  # (9, 6)

    def add(self, fk: tuple, pose: _Pose, chunk: int, f: np.ndarray, rows: np.ndarray) -> None:
        """fk: x, ẋ (3, G, B), J (3, G, 7, B), J̇q̇ (3, G, B) of the leaves' points (base frame);
        adds into f (7, B) and writes the 3G rows (3G, 7, B)."""
        x, xd, J, jd = fk
        _, G, b = x.shape
        # object frame: y = Rᵀ(x − t) − shift, ẏ = Rᵀẋ, curvature Rᵀ J̇q̇, Jacobian Rᵀ J
        y = pose.to_object(x)
        y -= self.shift
        yd = pose.rot(xd)
        hh = pose.rot(jd)
        jl = pose.rot(J)  # (3, G, 7, B)
        if not self.has_metric:
            rows[:] = jl.reshape(3 * G, 7, b)  # M = Σ JᵀJ (row order is irrelevant)
        for s in range(0, b, chunk):
            e = min(b, s + chunk)
            n = e - s
            yg = y[:, :, s:e].transpose(1, 2, 0)  # (G, n, 3)
            ydg = yd[:, :, s:e].transpose(1, 2, 0)
            vv = self.damp * ydg + hh[:, :, s:e].transpose(1, 2, 0)  # γẏ + Rᵀ J̇q̇
            grad = self._grad(yg - self.ref, n)
            if self.has_metric:
                low, xi = self._metric(yg, ydg, n)
                t1 = (vv[:, :, None, :] @ low)[:, :, 0]  # Lᵀ v
                # f − M J̇q̇ = −(k∇Φ + ξ) − M (γẏ + J̇q̇)
                force = -(self.gain * grad + xi) - (low @ t1[..., None])[..., 0]  # (G, n, 3)
                U = low.transpose(0, 1, 3, 2) @ jl[..., s:e].transpose(1, 3, 0, 2)  # Lᵀ J (G, n, 3, 7)
                rows[:, :, s:e] = U.transpose(0, 2, 3, 1).reshape(3 * G, 7, n)
            else:
                force = -(self.gain * grad) - vv
            f[:, s:e] += _sum(jl[..., s:e] * force.transpose(2, 0, 1)[:, :, None, :], (0, 1))

    def _grad(self, yc: np.ndarray, b: int) -> np.ndarray:
        """∇Φ (G, B, 3) of :meth:`Potential.grad` at ``yc`` (G, B, 3) = y − ref (m).

        Per centre t, r_t² and the softmax logit −r_t²/2σ² come from one matmul of
        [y, 1, |y|²] with [−2ζ_t; |ζ_t|²; 1] (and that times −1/2σ²). With unnormalised weights
        e_t = exp(logit_t − max logit), the sums Σ_t v_t (ζ_t, 1) for v ∈ {e·tanh(ηr)/r, e·r,
        e·log(1 + e^{−2ηr})} are one matmul and those for v ∈ {e, e·φ0} another; then
        Σ_t v_t (y − ζ_t) = (Σ_t v_t) y − Σ_t v_t ζ_t gives ∇Φ = Σ w·coef·d + Σ φ ∇w − tilt.
        The rounding of r² (~eps·|y|²) moves r only where r ~ 1e-8 m, where φ⊥ and
        tanh(ηr)/r are flat.
        """
        G = yc.shape[0]
        T = self.C1.shape[1]
        dt = yc.dtype
        ya = np.empty((G, b, 5), dtype=dt)
        ya[..., :3] = yc
        ya[..., 3] = 1.0
        ya[..., 4] = _sum(yc * yc, -1)
        # every (G, B, T) array is contiguous, or (G, ·, B, T) with contiguous (B, T) blocks: numpy's
        # loops then run over B·T elements at a time (strided views are 2-3× slower)
        r2 = ya @ self.Caug[0]  # r² (G, B, T)
        e = ya @ self.Caug[1]  # −r²/2σ²
        e -= e.max(-1, keepdims=True)
        np.maximum(e, self.lg_floor, out=e)  # weights below e^floor ≪ eps: no slow underflow in exp
        np.exp(e, out=e)  # unnormalised softmax weights
        np.maximum(r2, self.tiny, out=r2)
        r = np.sqrt(r2, out=r2)
        S = np.empty((G, 3, b, T), dtype=dt)
        ec = S[:, 0]
        np.multiply(r, self.m2eta, out=ec)
        np.expm1(ec, out=ec)  # e^{−2ηr} − 1
        den = ec + 2.0
        ec *= e
        ec /= np.multiply(den, r, out=S[:, 1])  # −e·tanh(ηr)/r (S[:, 1] as scratch)
        np.multiply(e, r, out=S[:, 1])
        np.log(den, out=den)
        np.multiply(e, den, out=S[:, 2])  # e·softplus(−2ηr)
        Z = (S.reshape(G, 3 * b, T) @ self.C1).reshape(G, 3, b, 4)
        Ze = e @ self.C1b  # (G, B, 8): Σ e (ζ, 1), Σ e φ0 (ζ, 1)
        Z[:, 2] *= self.inv_eta
        Z[:, 2] += Z[:, 1]
        Z[:, 2] += Ze[..., 4:]  # Σ e (φ⊥ + φ0) (ζ, 1)
        Z[:, 1] = Ze[..., :4]
        Z *= 1.0 / Ze[:, None, :, 3:4]  # normalised: rows −w·coef, w, w·φ
        D = Z[..., 3:] * yc[:, None] - Z[..., :3]  # Σ_t v_t (y − ζ_t), (G, 3, B, 3)
        return (Z[:, 2, :, 3:] * D[:, 1] - D[:, 2]) * self.inv_s2 - D[:, 0] - self.tilt

    def _metric(self, yg: np.ndarray, ydg: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
        """L (G, B, 3, 3) and ξ_M (G, B, 3) of :class:`CholeskyMetric` / :func:`curvature`.

        One forward pass carries the values and the tangent along ẏ (d out/dt); one reverse pass
        (vector-Jacobian product) gives ½ ∇_y(ẏᵀ M ẏ) = J_outᵀ c, c_o = s_o ẏ_i u_j for output o
        = L_ij (u = Lᵀẏ, s_o = sign of a diagonal output).
        """
        G = yg.shape[0]
        dt = yg.dtype
        z = (yg - self.m_shift) * self.m_iscale
        cl = self.clamp
        inm = (np.abs(z) < cl).astype(dt)  # (G, B, 3) the clamp's derivative
        Z = np.empty((G, 2, b, 3), dtype=dt)  # [clamped input; its rate along ẏ]
        np.minimum(np.maximum(z, -cl), cl, out=Z[:, 0])
        np.multiply(inm * ydg, self.m_iscale, out=Z[:, 1])
        X = (Z.reshape(G, 2 * b, 3) @ self.WT[0]).reshape(G, 2, b, -1)
        X[:, 0] += self.bT[0]
        masks = [(X[:, 0] > 0).astype(dt)]
        X *= masks[-1][:, None]
        for WT, bT in zip(self.WT[1:-1], self.bT[1:-1], strict=True):
            X = (X.reshape(G, 2 * b, -1) @ WT).reshape(G, 2, b, -1)
            X[:, 0] += bT
            masks.append((X[:, 0] > 0).astype(dt))
            X *= masks[-1][:, None]
        Y = (X.reshape(G, 2 * b, -1) @ self.WT[-1]).reshape(G, 2, b, 6)
        out = Y[:, 0] + self.bT[-1]  # (G, B, 6) raw outputs
        s6 = np.sign(out)
        s6[..., 3:] = 1.0
        low = ((out * s6) @ self.place + self.E9).reshape(G, b, 3, 3)  # diagonal |·| + eps
        ldot = ((Y[:, 1] * s6) @ self.place).reshape(G, b, 3, 3)  # L̇ along ẏ
        ydr = ydg[:, :, None, :]  # (G, B, 1, 3)
        u = (ydr @ low)[:, :, 0]  # Lᵀẏ
        u2 = (ydr @ ldot)[:, :, 0]  # L̇ᵀẏ
        mdot_yd = (ldot @ u[..., None] + low @ u2[..., None])[..., 0]  # Ṁẏ
        g = ((ydg[..., :, None] * u[..., None, :]).reshape(G, b, 9) @ self.take) * s6  # c (G, B, 6)
        for W, m in zip(self.W[:0:-1], masks[::-1], strict=True):
            g = g @ W
            g *= m
        half = (g @ self.W[0]) * inm
        half *= self.m_iscale  # ½ ∇_y(ẏᵀMẏ)
        return low, mdot_yd - half


class _GoalGroup:
    """Goal attractors (:class:`rmpcli.rmp.leaves.GoalAttractor`), stacked (A leaves, 4 rows
    each: √iso·J and √γ·vᵀJ for M = iso·I + γ v vᵀ). Parameters (A, 1); ``offset`` (3, A, 1) =
    goal shift + goal (m, leaf frame)."""

    def __init__(self, leaves: list, objframe: list[bool], shifts: list[np.ndarray], dtype: Any) -> None:
        dt = dtype

        def col(vals):
            return np.asarray(vals, dtype=np.float64).reshape(-1, 1).astype(dt)  # (A, 1)

        self.n_rows = 4 * len(leaves)
        self.obj = np.asarray(objframe)[None, :, None]  # (1, A, 1)
        self.any_obj = bool(np.any(objframe))
        goal = np.stack([np.zeros(3) if lf.goal is None else lf.goal.numpy() for lf in leaves])
        self.offset = (np.stack(shifts) + goal).T[:, :, None].astype(dt)  # (3, A, 1)
        self.gain_c = col([lf.gain * (lf.metric_scalar + lf.min_metric) for lf in leaves])
        self.alpha = col([lf.alpha for lf in leaves])
        self.damping = col([lf.damping for lf in leaves])
        self.c = col([lf.metric_scalar for lf in leaves])
        self.ell2 = col([lf.metric_length**2 for lf in leaves])
        self.eps = col([lf.min_metric for lf in leaves])

    def add(self, fk: tuple, pose: _Pose, chunk: int, f: np.ndarray, rows: np.ndarray) -> None:
        x, xd, J, jd = fk  # (3, A, B), …, (3, A, 7, B), (3, A, B)
        _, A, b = x.shape
        if self.any_obj:
            ob = self.obj
            y = np.where(ob, pose.to_object(x), x)
            yd = np.where(ob, pose.rot(xd), xd)
            hh = np.where(ob, pose.rot(jd), jd)
            jl = np.where(ob[..., None], pose.rot(J), J)
        else:
            y, yd, hh, jl = x, xd, jd, J
        v = y - self.offset  # y − goal
        s = _dot(v, v)  # (A, B)
        inv = 1.0 / (self.ell2 + s)
        gam = self.c * inv
        iso = self.ell2 * gam + self.eps
        vy = _dot(v, yd)
        yy = _dot(yd, yd)
        rr = np.maximum(np.sqrt(s), 1e-30)
        coef = self.gain_c * np.tanh(self.alpha * rr) / rr
        g2c = self.c * inv * inv  # γ²/c (0 for c = 0)
        xi = (-2.0 * self.ell2 * g2c * vy) * yd + (gam * yy + self.ell2 * g2c * yy - g2c * vy * vy) * v
        force = -coef * v - self.damping * (iso * yd + (gam * vy) * v) - xi
        force -= iso * hh + (gam * _dot(v, hh)) * v  # − M J̇q̇
        f += _sum(jl * force[:, :, None, :], (0, 1))
        rows[: 3 * A] = (jl * np.sqrt(iso)[:, None, :]).reshape(3 * A, 7, b)
        rows[3 * A :] = _sum(jl * v[:, :, None, :], 0) * np.sqrt(gam)[:, None, :]  # √γ vᵀ J


# ---- obstacles: x, ẋ (3, 1, K, B) -> d (O, K, B), ∇d (3, O, K, B), ẋᵀ∇²dẋ (O, K, B) -------------


def _safe_norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.maximum(_dot(v, v), np.finfo(v.dtype).tiny))


def _sphere(p: dict, x: np.ndarray, xd: np.ndarray):
    v = x - p["center"]
    r = _safe_norm(v)
    u = v / r
    ud = _dot(u, xd)
    return r - p["radius"], u, (_dot(xd, xd) - ud * ud) / r


def _capsule(p: dict, x: np.ndarray, xd: np.ndarray):
    e = p["e"]
    rel = x - p["p0"]
    s_raw = _dot(rel, e) / p["ell2"]
    s = np.clip(s_raw, 0.0, 1.0)
    v = rel - s * e
    r = _safe_norm(v)
    u = v / r
    interior = (s_raw > 0) & (s_raw < 1)
    e_hat = p["e_hat"]
    xd_eff = xd - (interior * _dot(xd, e_hat)) * e_hat
    ud = _dot(u, xd)
    return r - p["radius"], u, (_dot(xd_eff, xd_eff) - ud * ud) / r


def _cylinder(p: dict, x: np.ndarray, xd: np.ndarray):
    ax = p["axis"]
    v = x - p["center"]
    a = _dot(v, ax)
    wv = v - a * ax
    rho = _safe_norm(wv)
    w = wv / rho
    one = x.dtype.type(1.0)
    sg = np.where(a < 0, -one, one)
    dr = rho - p["radius"]
    da = np.abs(a) - p["half_length"]
    w_xd, a_xd = _dot(w, xd), _dot(ax, xd)
    p_xd2 = _dot(xd, xd) - a_xd * a_xd
    side_curv = (p_xd2 - w_xd * w_xd) / rho
    rim = (dr > 0) & (da > 0)
    d_rim = np.sqrt(np.where(rim, dr * dr + da * da, one))
    g_rim = (dr * w + (da * sg) * ax) / d_rim
    f_curv = w_xd * w_xd + a_xd * a_xd + dr * (p_xd2 - w_xd * w_xd) / rho
    rim_curv = (f_curv - _dot(g_rim, xd) ** 2) / d_rim
    is_side = ~rim & (dr >= da)
    d = np.where(rim, d_rim, np.where(is_side, dr, da))
    grad = np.where(rim, g_rim, np.where(is_side, w, sg * ax))
    curv = np.where(rim, rim_curv, np.where(is_side, side_curv, 0.0))
    return d, grad, curv


def _box(p: dict, x: np.ndarray, xd: np.ndarray):
    rot = p["R"]  # (3, 3, O, 1, 1): R[j, i] = box axis i's base-frame component j
    pl = _sum(rot * (x - p["center"])[:, None], 0)  # local Rᵀ(x − c), (3, O, K, B)
    pd = _sum(rot * xd[:, None], 0)
    one = x.dtype.type(1.0)
    s = np.where(pl < 0, -one, one)
    qv = np.abs(pl) - p["half_extents"]
    pos = qv > 0
    outside = pos.any(0)
    qp = np.maximum(qv, 0.0)
    d_out = _safe_norm(qp)
    g_out = s * qp / d_out
    curv_out = (_dot(pd * pd, pos) - _dot(g_out, pd) ** 2) / d_out
    k = qv.argmax(0)
    d_in = np.take_along_axis(qv, k[None], 0)[0]
    g_in = (k == np.arange(3).reshape(3, 1, 1, 1)) * s
    d = np.where(outside, d_out, d_in)
    g_loc = np.where(outside, g_out, g_in)
    curv = np.where(outside, curv_out, 0.0)
    return d, _sum(rot * g_loc[None], 1), curv  # R g_loc


_SHAPES = {"Sphere": _sphere, "Capsule": _capsule, "Cylinder": _cylinder, "Box": _box}


def _obstacle_params(kind: str, obstacles: list, dtype: Any) -> dict:
    """Stacked float64 -> ``dtype`` parameters of same-shape obstacles: vectors (3, O, 1, 1),
    scalars (O, 1, 1), box rotations (3, 3, O, 1, 1) (to broadcast against (3, O, K, B))."""
    def vec(name):
        vals = []
        for o in obstacles:
            v = getattr(o, name).detach().cpu().numpy().astype(np.float64)
            if v.ndim != (2 if name == "R" else 1):
                raise NotImplementedError(f"FastPolicy: batched obstacle parameter {kind}.{name} {v.shape}")
            vals.append(v)
        return np.stack(vals)

    def sca(name):
        return np.asarray([float(getattr(o, name)) for o in obstacles]).reshape(-1, 1, 1)

    def col(v):  # (O, 3) -> (3, O, 1, 1)
        return v.T[:, :, None, None]

    if kind == "Sphere":
        p = {"center": col(vec("center")), "radius": sca("radius")}
    elif kind == "Capsule":
        p0, p1 = vec("p0"), vec("p1")
        e = p1 - p0
        ell2 = np.maximum((e * e).sum(-1), np.finfo(dtype).tiny)
        p = {"p0": col(p0), "e": col(e), "ell2": ell2.reshape(-1, 1, 1),
             "e_hat": col(e / np.sqrt(ell2)[:, None]), "radius": sca("radius")}
    elif kind == "Cylinder":
        ax = vec("axis")
        ax = ax / np.sqrt(np.maximum((ax * ax).sum(-1), np.finfo(dtype).tiny))[:, None]
        p = {"center": col(vec("center")), "axis": col(ax), "radius": sca("radius"),
             "half_length": sca("half_length")}
    else:
        p = {"center": col(vec("center")), "half_extents": col(vec("half_extents")),
             "R": vec("R").transpose(1, 2, 0)[..., None, None]}
    return {k: v.astype(dtype) for k, v in p.items()}


class _CollisionGroup:
    """Collision leaves with one obstacle shape on the same K points, stacked (O leaves; one
    row per (leaf, point): √m ∇dᵀ J). ``radii`` (O, K, 1) m, barrier parameters (O, 1, 1)."""

    def __init__(self, leaves: list, maps: list, n_points: int, dtype: Any) -> None:
        kind = type(maps[0].obstacle).__name__
        self.fn = _SHAPES[kind]
        self.obst = _obstacle_params(kind, [m.obstacle for m in maps], dtype)
        radii = [np.broadcast_to(np.asarray(m.radius, dtype=np.float64), (n_points,)) for m in maps]
        self.radii = np.stack(radii)[:, :, None].astype(dtype)  # (O, K, 1) m
        self.barrier = _barrier_params(leaves, (len(leaves), 1, 1), dtype)
        self.n_rows = len(leaves) * n_points

    def add(self, fk: tuple, pose: _Pose, chunk: int, f: np.ndarray, rows: np.ndarray) -> None:
        x, xd, J, jd = fk  # (3, K, B), (3, K, B), (3, K, 7, B), (3, K, B)
        b = x.shape[-1]
        d, g, curv = self.fn(self.obst, x[:, None], xd[:, None])  # (O, K, B), (3, O, K, B), (O, K, B)
        jr = _sum(g[:, :, :, None, :] * J[:, None], 0)  # ∇dᵀ J, (O, K, 7, B)
        yd = _dot(g, xd[:, None])
        hh = _dot(g, jd[:, None]) + curv  # ∇dᵀ J̇q̇ + ẋᵀ∇²dẋ
        fl, ml = _barrier(d - self.radii, yd, self.barrier)
        fl -= ml * hh
        f += _sum(jr * fl[:, :, None, :], (0, 1))
        np.sqrt(ml, out=ml)
        jr *= ml[:, :, None, :]
        rows[:] = jr.reshape(-1, 7, b)


# ---------------------------------------------------------------------------------------------


@dataclass
class _Leaf:
    name: str
    kind: str  # learned | goal | joint_limit | damping | velocity_cap | collision
    leaf: Any  # the torch leaf object (LearnedLeaf for learned)
    points: list[int]
    taskmap: Any = None
    object_frame: bool = False
    shift: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) m, goal shift


class _Plan:
    """The compiled evaluation of one set of leaves: the points it needs (``sel``), its leaf
    groups (group, point slice, row slice), ``n_rows`` and the joint-space group."""

    def __init__(self, chain: _Chain, leaves: list[_Leaf], dtype: Any) -> None:
        pts: list[int] = []
        self.groups: list[tuple[Any, slice, slice]] = []
        self.n_rows = 0
        by_kind: dict[Any, list[_Leaf]] = {}
        for lf in leaves:
            if lf.kind == "learned":
                met = lf.leaf.metric
                key: Any = ("learned", int(lf.leaf.potential.centers.shape[0]),
                            None if met is None else (tuple(met.hidden), len(met.layers)))
            elif lf.kind == "collision":
                key = ("collision", type(lf.taskmap.obstacle).__name__, tuple(lf.points))
            elif lf.kind == "goal":
                key = ("goal",)
            else:
                key = ("joint",)
            by_kind.setdefault(key, []).append(lf)
        joint: dict[str, list] = {"joint_limit": [], "damping": [], "velocity_cap": []}
        for key, grp in by_kind.items():
            if key[0] == "joint":
                for lf in grp:
                    joint[lf.kind].append(lf.leaf)
                continue
            if key[0] == "learned":
                p = [lf.points[0] for lf in grp]
                g: Any = _LearnedGroup([lf.leaf for lf in grp], [lf.shift for lf in grp], dtype)
            elif key[0] == "goal":
                p = [lf.points[0] for lf in grp]
                g = _GoalGroup([lf.leaf for lf in grp], [lf.object_frame for lf in grp],
                               [lf.shift for lf in grp], dtype)
            else:
                p = list(grp[0].points)
                g = _CollisionGroup([lf.leaf for lf in grp], [lf.taskmap for lf in grp], len(p), dtype)
            self.groups.append((g, slice(len(pts), len(pts) + len(p)), slice(self.n_rows, self.n_rows + g.n_rows)))
            pts.extend(p)
            self.n_rows += g.n_rows
        self.joint = _JointGroup(joint["joint_limit"], joint["damping"], joint["velocity_cap"], dtype) \
            if any(joint.values()) else None
        self.sel = chain.select(pts, dtype) if pts else None


class FastPolicy:
    """numpy twin of a compiled :class:`rmpcli.policy.Policy`: q̈ = RMPflow(q, q̇), batched.

    Build with :meth:`from_policy`. :meth:`evaluate` (q, q̇) -> q̈ (B, 7) rad/s²;
    :meth:`root_rmp` the summed root RMP of a subset of leaves; :meth:`set_object_pose` moves
    the object frame (as ``Policy.set_object_pose``). Not thread-safe for concurrent pose changes.

    Attributes: ``dtype`` (np.float64 or np.float32), ``leaf_names`` (tree order), ``rcond``.
    """

    def __init__(self, chain: _Chain, leaves: list[_Leaf], dtype: Any, rcond: float,
                 pose: tuple[np.ndarray, np.ndarray]) -> None:
        self.dtype = dtype
        self.rcond = float(rcond)
        self._chain = chain
        self._S3 = chain.S[:, :3].astype(dtype)  # (7, 3, 4)
        self._leaves = {lf.name: lf for lf in leaves}
        self.leaf_names = [lf.name for lf in leaves]
        self._plans: dict[frozenset, _Plan] = {}
        self._all = self._plan(None)
        self._R, self._t = pose[0].astype(dtype), pose[1].astype(dtype)
        #: rows evaluated together by the learned leaves' potential and network: large batches run
        #: in chunks whose (leaf, row, centre) arrays stay in the CPU cache
        self.chunk = 128

    # -- building ------------------------------------------------------------------------------

    @classmethod
    def from_policy(cls, policy: Any, dtype: Any = np.float64) -> FastPolicy:
        """Extract every parameter of ``policy`` (a :class:`rmpcli.policy.Policy`) in float64.

        The object pose is the policy's current one. Raises ``NotImplementedError`` naming the
        first leaf, task map or obstacle the fast path does not support.
        """
        from rmpcli.learn.metric import CholeskyMetric
        from rmpcli.learn.potential import Potential
        from rmpcli.rmp import leaves as L
        from rmpcli.rmp.learned import LearnedLeaf
        from rmpcli.rmp.taskmaps import Identity, RigidTransform, SphereDistance

        dtype = np.dtype(dtype).type
        if dtype not in (np.float64, np.float32):
            raise ValueError(f"FastPolicy dtype must be float64 or float32, got {dtype}")
        tree, model = policy.tree, policy.model
        bad_shared = set(tree._shared) - {"fk"}
        if bad_shared:
            raise NotImplementedError(f"FastPolicy: shared maps {sorted(bad_shared)}; only the robot's 'fk'")
        chain = _Chain(model)
        object_maps = list(getattr(policy, "_object_maps", []))
        n_pts = int(model.n_points)
        out: list[_Leaf] = []
        for e in tree._leaves.values():
            name, leaf, tm = e.name, e.leaf, e.taskmap
            kind = type(leaf).__name__
            where = f"leaf {name!r} ({kind}, task map {type(tm).__name__})"
            if e.shared is None:
                if not isinstance(tm, Identity):
                    raise NotImplementedError(f"FastPolicy: {where} is not supported (root leaves need Identity)")
                ok = {L.JointLimit: "joint_limit", L.Damping: "damping", L.VelocityCap: "velocity_cap"}
                if type(leaf) not in ok:
                    raise NotImplementedError(f"FastPolicy: {where} is not supported on the joint space")
                out.append(_Leaf(name, ok[type(leaf)], leaf, []))
                continue
            pts = [int(p) for p in e.points]
            if any(not 0 <= p < n_pts for p in pts):
                raise NotImplementedError(f"FastPolicy: {where} uses points {pts} outside the model's {n_pts}")
            if type(leaf) is L.CollisionAvoidance:
                if type(tm) is not SphereDistance or type(tm.obstacle) not in _obstacle_types():
                    obst = type(getattr(tm, "obstacle", None)).__name__
                    raise NotImplementedError(f"FastPolicy: {where} with obstacle {obst} is not supported "
                                              f"(supported: {', '.join(sorted(_SHAPES))})")
                if not isinstance(tm.radius, float) and len(tm.radius) != len(pts):
                    raise NotImplementedError(f"FastPolicy: {where}: {len(tm.radius)} radii for {len(pts)} points")
                _obstacle_params(type(tm.obstacle).__name__, [tm.obstacle], np.float64)  # batched params raise
                out.append(_Leaf(name, "collision", leaf, pts, tm))
                continue
            if type(leaf) not in (L.LearnedAdapter, L.GoalAttractor) or len(pts) != 1:
                raise NotImplementedError(f"FastPolicy: {where} on points {pts} is not supported")
            if tm is None:
                obj, shift = False, np.zeros(3)
            elif type(tm) is RigidTransform and tm.dim == 3:
                if not any(tm is m for m in object_maps):
                    raise NotImplementedError(f"FastPolicy: {where}: a rigid transform that does not follow the "
                                              "object pose")
                obj, shift = True, tm.shift.detach().cpu().numpy().astype(np.float64)
            else:
                raise NotImplementedError(f"FastPolicy: {where} is not supported")
            if type(leaf) is L.GoalAttractor:
                out.append(_Leaf(name, "goal", leaf, pts, tm, obj, shift))
                continue
            inner = leaf.leaf
            met = inner.metric
            if type(inner) is not LearnedLeaf or type(inner.potential) is not Potential \
                    or inner.potential.dim != 3:
                raise NotImplementedError(f"FastPolicy: {where}: learned leaf of type {type(inner).__name__}")
            if met is not None:
                arch = met.architecture() if type(met) is CholeskyMetric else {}
                if arch.get("activation") != "relu" or arch.get("diag") != "abs_plus_eps" or arch.get("dim") != 3:
                    raise NotImplementedError(f"FastPolicy: {where}: metric {type(met).__name__} {arch}")
            if not obj:
                raise NotImplementedError(f"FastPolicy: {where}: learned leaves need an object-frame map")
            out.append(_Leaf(name, "learned", inner, pts, tm, obj, shift))
        R, t = np.eye(3)[None], np.zeros((1, 3))
        if object_maps:
            m0 = object_maps[0]
            for m in object_maps[1:]:
                if m.R.shape != m0.R.shape or not (bool((m.R == m0.R).all()) and bool((m.t == m0.t).all())):
                    raise NotImplementedError("FastPolicy: the object maps have different poses")
            R = m0.R.detach().cpu().numpy().astype(np.float64).reshape(-1, 3, 3)
            t = m0.t.detach().cpu().numpy().astype(np.float64).reshape(-1, 3)
        fast = cls(chain, out, dtype, float(tree.rcond), (R, t))
        fast._check_fk(model)
        return fast

    def _check_fk(self, model: Any) -> None:
        """Cross-check the own kinematics against ``model.forward`` at two random states."""
        import torch

        rng = np.random.default_rng(0)
        lo, hi = model.lower.cpu().numpy().astype(np.float64), model.upper.cpu().numpy().astype(np.float64)
        q = lo + (hi - lo) * rng.uniform(size=(2, 7))
        qd = rng.normal(size=(2, 7))
        sel = self._chain.select(list(range(int(model.n_points))), np.float64)
        x, _, J, jd = _fk(self._chain.S[:, :3], np.ascontiguousarray(q.T), np.ascontiguousarray(qd.T), sel)
        x, J, jd = x.transpose(2, 1, 0), J.transpose(3, 1, 0, 2), jd.transpose(2, 1, 0)
        with torch.no_grad():
            xt, Jt, jdt = model.forward(torch.as_tensor(q, dtype=model.dtype), torch.as_tensor(qd, dtype=model.dtype))
        tol = 1e-8 if model.dtype == torch.float64 else 1e-4
        err = max(float(np.abs(x - xt.double().numpy()).max()), float(np.abs(J - Jt.double().numpy()).max()),
                  float(np.abs(jd - jdt.double().numpy()).max()))
        if not err <= tol:
            raise RuntimeError(f"FastPolicy: own forward kinematics differ from PandaModel.forward by {err:.3g}")

    def _plan(self, include: Iterable[str] | None) -> _Plan:
        key = frozenset(self.leaf_names if include is None else include)
        plan = self._plans.get(key)
        if plan is None:
            missing = sorted(key - set(self._leaves))
            if missing:
                raise KeyError(f"unknown leaves {missing}")
            plan = _Plan(self._chain, [self._leaves[n] for n in self.leaf_names if n in key], self.dtype)
            self._plans[key] = plan
        return plan

    # -- state -----------------------------------------------------------------------------------

    def set_object_pose(self, T_base_object: Any) -> None:
        """Move the object: ``T_base_object`` (4, 4) or (B, 4, 4), the object frame in the base
        frame (m); every learned leaf and object-frame goal attractor follows."""
        T = np.asarray(T_base_object, dtype=np.float64)
        if T.shape[-2:] != (4, 4) or T.ndim not in (2, 3):
            raise ValueError(f"object pose must be (4, 4) or (B, 4, 4), got {T.shape}")
        T = T.reshape(-1, 4, 4)
        self._R = np.ascontiguousarray(T[:, :3, :3], dtype=self.dtype)
        self._t = np.ascontiguousarray(T[:, :3, 3], dtype=self.dtype)

    # -- evaluation ------------------------------------------------------------------------------

    def root_rmp(self, q: Any, qd: Any, leaves: Iterable[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Root natural RMP summed over ``leaves`` (default all): f (B, 7), M (B, 7, 7).

        ``q`` (B, 7) rad, ``qd`` (B, 7) rad/s (array-likes, cast to ``dtype``)."""
        plan = self._plan(leaves)
        q = np.asarray(q, dtype=self.dtype)
        qd = np.asarray(qd, dtype=self.dtype)
        if q.ndim != 2 or q.shape[1] != 7 or qd.shape != q.shape:
            raise ValueError(f"q and qd must both be (B, 7), got {q.shape} and {qd.shape}")
        b = q.shape[0]
        qT = np.ascontiguousarray(q.T)
        qdT = np.ascontiguousarray(qd.T)
        f = np.zeros((7, b), dtype=self.dtype)  # batch last until the end
        M = np.zeros((b, 7, 7), dtype=self.dtype)
        if plan.sel is not None and b:
            x, xd, J, jd = _fk(self._S3, qT, qdT, plan.sel)
            pose = _Pose(self._R, self._t, b)
            rows = np.empty((plan.n_rows, 7, b), dtype=self.dtype)
            for g, ps, rs in plan.groups:
                g.add((x[:, ps], xd[:, ps], J[:, ps], jd[:, ps]), pose, self.chunk, f, rows[rs])
            At = rows.transpose(2, 0, 1)  # (B, rows, 7)
            np.matmul(At.transpose(0, 2, 1), At, out=M)  # Σ_rows A Aᵀ
        if plan.joint is not None:
            mdiag = np.zeros((7, b), dtype=self.dtype)
            plan.joint.add(qT, qdT, f, mdiag)
            M.reshape(b, 49)[:, ::8] += mdiag.T
        return np.ascontiguousarray(f.T), M

    def evaluate(self, q: Any, qd: Any, include: Iterable[str] | None = None) -> np.ndarray:
        """Resolved joint acceleration q̈ = M_r^† f_r, (B, 7) rad/s², for q (B, 7) rad, q̇ (B, 7) rad/s."""
        f, M = self.root_rmp(q, qd, include)
        return resolve(f, M, self.rcond)

    __call__ = evaluate


def _obstacle_types() -> tuple[type, ...]:
    """The obstacle classes of :mod:`rmpcli.rmp.taskmaps` with a numpy twin in ``_SHAPES``."""
    from rmpcli.rmp.taskmaps import Box, Capsule, Cylinder, Sphere

    return (Sphere, Capsule, Cylinder, Box)
