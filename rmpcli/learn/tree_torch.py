"""A differentiable copy of a compiled tree, in torch, for training the learned leaves through RMPflow.

:class:`TorchTree` is built from a :class:`~rmpcli.engine.program.Program` (the arrays the compiled
engine runs) and evaluates the same q̈ (the tests: to 1e-9 on random states, for every leaf type):
forward kinematics of the chain, every leaf's natural RMP, the pullbacks and the resolve. The learned
leaves' metric networks (and, with ``train_warp``, their warps' weights) are its parameters; everything
else is a constant. Training only: every user call runs the compiled engine, with the weights
:meth:`TorchTree.metric_arrays` exports.

Forward kinematics is the engine's closed form (:mod:`rmpcli.engine.kinematics`) on its chain:
pytorch-kinematics parses the URDF's joint origins in float32, which alone leaves ~3.5e-6 relative q̈
error against the engine (``docs/benchmarks/tree_fit.md``); the tests check this FK against
pytorch-kinematics and pybullet as well.

Shapes: ``q``, ``qd`` (B, n) rad, rad/s; object poses ``R`` (B, 3, 3), ``t`` (B, 3) m (T_base_object);
q̈ (B, n) rad/s²; control points (B, P, 3) m, base frame.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from rmpcli.engine.program import _ARRAYS, Program
from rmpcli.learn import leaves_torch as lt

Tensor = torch.Tensor
_A = {name: i for i, name in enumerate(_ARRAYS)}


def _cross(a: Tensor, b: Tensor) -> Tensor:
    return torch.linalg.cross(a, b, dim=-1)


class TorchTree(nn.Module):
    """The tree of ``program`` in torch (see the module doc); float64."""

    def __init__(self, program: Program, train_warp: bool = False) -> None:
        super().__init__()
        self.program = program
        self.n = program.chain.n_joints
        arr = {k: np.asarray(program.arrays[_A[k]]) for k in _ARRAYS}
        self._np = arr

        def c(name: str, dtype=torch.float64) -> Tensor:
            return torch.as_tensor(arr[name], dtype=dtype)

        self.S, self.pt_frame, self.pt_local = c("S"), arr["pt_frame"], c("pt_local")
        self.lrn_i, self.lrn_f = arr["lrn_i"], c("lrn_f")
        self.metrics = nn.ModuleList()
        self.warp_w = nn.ParameterList()
        self.has_warp: list[bool] = []
        w = arr["lrn_w"]
        for g in range(arr["lrn_i"].shape[0]):
            _, _, _, l0, nl, hm, k0, nk = (int(v) for v in arr["lrn_i"][g])
            layers = nn.ParameterList()
            if hm:
                for row in arr["lrn_layers"][l0:l0 + nl]:
                    n_in, n_out, wto, bo = (int(v) for v in row)
                    layers.append(nn.Parameter(torch.as_tensor(w[wto:wto + n_in * n_out].reshape(n_in, n_out).copy())))
                    layers.append(nn.Parameter(torch.as_tensor(w[bo:bo + n_out].copy())))
            self.metrics.append(layers)
            self.has_warp.append(nk > 0)
            ww = torch.as_tensor(arr["lrn_ww"][k0:k0 + nk].copy()) if nk else torch.zeros(0, 3, dtype=torch.float64)
            self.warp_w.append(nn.Parameter(ww, requires_grad=bool(train_warp and nk)))
        self.kinds = list(program.kinds)

    # ----------------------------------------------------------------------------------------- kinematics

    def fk(self, q: Tensor, qd: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Every point's x (B, P, 3) m, ẋ (B, P, 3), J (B, P, 3, n) m/rad, J̇q̇ (B, P, 3) m/s², base frame."""
        B, n = q.shape
        c, s = torch.cos(q), torch.sin(q)
        rot = torch.eye(3, dtype=q.dtype).expand(B, 3, 3)
        pos = torch.zeros(B, 3, dtype=q.dtype)
        frames = [(rot, pos)]
        for j in range(n):
            S = self.S[j, :3]
            col0 = S[:, 0] * c[:, j, None] + S[:, 1] * s[:, j, None]
            col1 = S[:, 1] * c[:, j, None] - S[:, 0] * s[:, j, None]
            G = torch.stack([col0, col1, S[:, 2].expand(B, 3)], -1)  # (B, 3, 3)
            pos = pos + rot @ S[:, 3]
            rot = rot @ G
            frames.append((rot, pos))
        a = torch.stack([f[0][:, :, 2] for f in frames[1:]], 1)  # (B, n, 3) joint axes
        o = torch.stack([f[1] for f in frames[1:]], 1)  # (B, n, 3) joint origins
        v = a * qd[..., None]
        w = torch.cumsum(v, 1)
        ad = _cross(w, a)
        od = _cross(w, o) - torch.cumsum(_cross(v, o), 1)
        rots = torch.stack([f[0] for f in frames], 1)  # (B, n+1, 3, 3)
        poss = torch.stack([f[1] for f in frames], 1)
        k = torch.as_tensor(self.pt_frame)
        loc = self.pt_local
        X = (rots[:, k] @ loc[:, :3, None])[..., 0] + poss[:, k] * loc[:, 3, None]  # (B, P, 3)
        mask = (torch.arange(n)[None, :] < k[:, None]).to(q.dtype)  # (P, n): joint j moves point p
        r = X[:, :, None, :] - o[:, None]  # (B, P, n, 3)
        Jc = _cross(a[:, None].expand_as(r), r) * mask[None, :, :, None]
        XD = (Jc * qd[:, None, :, None]).sum(2)
        h = _cross(ad[:, None].expand_as(r), r) + _cross(a[:, None].expand_as(r), XD[:, :, None] - od[:, None])
        JD = (h * (qd[:, None, :] * mask[None])[..., None]).sum(2)
        return X, XD, Jc.transpose(2, 3), JD

    # ----------------------------------------------------------------------------------------- learned leaves

    def _metric(self, g: int, y: Tensor, yd: Tensor) -> tuple[Tensor, Tensor]:
        """L (B, 3, 3) and ξ_M (B, 3) of learned leaf g (:mod:`rmpcli.engine.metric`'s two passes)."""
        f = self.lrn_f[g]
        shift = torch.as_tensor(self._np["lrn_ms"][g])
        scale, clamp, eps = f[4], f[5], f[6]
        z = (y - shift) / scale
        live = [(torch.abs(z) < clamp).to(y.dtype)]
        h = torch.clamp(z, -float(clamp), float(clamp))
        t = live[0] * yd / scale
        params: list[Tensor] = [p for p in self.metrics[g].parameters()]
        nl = len(params) // 2
        for li in range(nl):
            WT, b = params[2 * li], params[2 * li + 1]
            h = h @ WT + b
            t = t @ WT
            if li < nl - 1:
                on = (h > 0.0).to(y.dtype)
                live.append(on)
                h = h * on
                t = t * on
        m = y.shape[1]
        sg = torch.sign(h[:, :m])
        rows, cols = torch.tril_indices(m, m, -1)
        L = torch.diag_embed(torch.abs(h[:, :m]) + eps)
        Ld = torch.diag_embed(sg * t[:, :m])
        L = L.index_put((torch.arange(len(y))[:, None], rows[None], cols[None]), h[:, m:])
        Ld = Ld.index_put((torch.arange(len(y))[:, None], rows[None], cols[None]), t[:, m:])
        u = (L * yd[..., None]).sum(1)  # Lᵀẏ
        u2 = (Ld * yd[..., None]).sum(1)
        xi = (Ld @ u[..., None])[..., 0] + (L @ u2[..., None])[..., 0]
        G = torch.cat([sg * yd * u, yd[:, rows] * u[:, cols]], -1)  # ½∂|Lᵀẏ|²/∂o per output o
        for li in range(nl - 1, -1, -1):
            G = (G @ params[2 * li].T) * live[li]
        return L, xi - G / scale

    def _potential_grad(self, g: int, y: Tensor) -> Tensor:
        """∇Φ (B, 3) of learned leaf g (:func:`rmpcli.engine.potential.value_grad_row`)."""
        c0, nc = int(self.lrn_i[g, 1]), int(self.lrn_i[g, 2])
        C = torch.as_tensor(self._np["lrn_C"][c0:c0 + nc])
        bias = torch.as_tensor(self._np["lrn_b"][c0:c0 + nc])
        tilt = torch.as_tensor(self._np["lrn_tilt"][g])
        sigma, eta = float(self.lrn_f[g, 2]), float(self.lrn_f[g, 3])
        k = 0.5 / (sigma * sigma)
        d = y[:, None, :] - C[None]
        r2 = (d * d).sum(-1)
        w = torch.softmax(-k * r2, dim=1)
        r = torch.sqrt(r2 + 1e-300)
        er = eta * r
        u = torch.exp(-2.0 * er)
        phi = r + torch.log1p(u) / eta + bias[None]
        coef = torch.where(er < 1e-4, eta * (1.0 - er * er / 3.0), (1.0 - u) / ((1.0 + u) * r))
        sd = torch.einsum("bt,btm->bm", w, d)
        scd = torch.einsum("bt,btm->bm", w * coef, d)
        spd = torch.einsum("bt,btm->bm", w * phi, d)
        pbar = (w * phi).sum(1, keepdim=True)
        return scd + (pbar * sd - spd) * (2.0 * k) - tilt

    def _warp(self, g: int, y: Tensor, yd: Tensor, J: Tensor, hh: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(ψ(y), J_ψẏ, J_ψJ, J_ψ·hh + ẏᵀ∇²ψẏ) (:func:`rmpcli.engine.warp.warp_into`)."""
        k0, nk = int(self.lrn_i[g, 6]), int(self.lrn_i[g, 7])
        C = torch.as_tensor(self._np["lrn_wc"][k0:k0 + nk])
        W = self.warp_w[g]
        inv2 = 1.0 / float(self.lrn_f[g, 10]) ** 2
        d = y[:, None, :] - C[None]  # (B, K, 3)
        kern = torch.exp(-0.5 * (d * d).sum(-1) * inv2)  # (B, K)
        dy = (d * yd[:, None, :]).sum(-1)
        yy = (yd * yd).sum(-1, keepdim=True)
        delta = kern @ W
        Jd = -torch.einsum("bk,kj,bki->bji", kern, W, d) * inv2  # [j, i] = ∂δ_j/∂y_i
        curv = (kern * (dy * dy * inv2 - yy) * inv2) @ W
        eye = torch.eye(3, dtype=y.dtype)
        Jp = eye + Jd
        return y + delta, (Jp @ yd[..., None])[..., 0], Jp @ J, (Jp @ hh[..., None])[..., 0] + curv

    def learned_rmp(self, g: int, X, XD, J, JD, R, t) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Leaf g's (y, ẏ, J_y, f, M) at the rows' kinematics (its coordinates after its warp)."""
        p = int(self.lrn_i[g, 0])
        off = self.lrn_f[g, 7:10]
        Rt = R.transpose(1, 2)
        y = (Rt @ (X[:, p] - t)[..., None])[..., 0] - off
        yd = (Rt @ XD[:, p, :, None])[..., 0]
        Jy = Rt @ J[:, p]
        hh = (Rt @ JD[:, p, :, None])[..., 0]
        if self.has_warp[g]:
            y, yd, Jy, hh = self._warp(g, y, yd, Jy, hh)
        gain, damp = self.lrn_f[g, 0], self.lrn_f[g, 1]
        grad = self._potential_grad(g, y)
        if self.lrn_i[g, 5]:
            L, xi = self._metric(g, y, yd)
            M = L @ L.transpose(1, 2)
            f = -(gain * grad + xi) - damp * (M @ yd[..., None])[..., 0]
        else:
            M = torch.eye(3, dtype=y.dtype).expand(len(y), 3, 3)
            f = -gain * grad - damp * yd
        return y, yd, Jy, f - (M @ hh[..., None])[..., 0], M

    # ----------------------------------------------------------------------------------------- the root

    def root(self, q: Tensor, qd: Tensor, R: Tensor, t: Tensor, enable=None) -> tuple[Tensor, Tensor]:
        """Root f (B, n), M (B, n, n) of the enabled leaves (``enable`` (n_leaves,) bool, None = all)."""
        f, M, _ = self.root_and_points(q, qd, R, t, enable)
        return f, M

    def root_and_points(self, q: Tensor, qd: Tensor, R: Tensor, t: Tensor,
                        enable=None) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`root` and every point's position (B, P, 3) m, base frame (the forward kinematics it used)."""
        a = self._np
        en = np.ones(len(self.kinds), bool) if enable is None else np.asarray(enable, bool)
        X, XD, J, JD = self.fk(q, qd)
        B, n = q.shape
        f = torch.zeros(B, n, dtype=q.dtype)
        M = torch.zeros(B, n, n, dtype=q.dtype)
        diag = torch.zeros(B, n, dtype=q.dtype)
        k = 0
        for g in range(a["lrn_i"].shape[0]):
            if en[k]:
                _, _, Jy, fl, Ml = self.learned_rmp(g, X, XD, J, JD, R, t)
                f = f + (Jy.transpose(1, 2) @ fl[..., None])[..., 0]
                M = M + Jy.transpose(1, 2) @ Ml @ Jy
            k += 1
        for g in range(a["goal_i"].shape[0]):
            if en[k]:
                p, obj = int(a["goal_i"][g, 0]), bool(a["goal_i"][g, 1])
                off = torch.as_tensor(a["goal_off"][g])
                Rl = R.transpose(1, 2) if obj else torch.eye(3, dtype=q.dtype).expand(B, 3, 3)
                y = (Rl @ (X[:, p] - (t if obj else 0.0))[..., None])[..., 0] - off
                yd, Jy, hh = (Rl @ XD[:, p, :, None])[..., 0], Rl @ J[:, p], (Rl @ JD[:, p, :, None])[..., 0]
                fl, Ml = lt.goal(y, yd, torch.as_tensor(a["goal_f"][g]))
                f = f + (Jy.transpose(1, 2) @ (fl - (Ml @ hh[..., None])[..., 0])[..., None])[..., 0]
                M = M + Jy.transpose(1, 2) @ Ml @ Jy
            k += 1
        joint = [("jl_lo", lambda g: lt.joint_limit(q, qd, torch.as_tensor(a["jl_lo"][g]),
                                                    torch.as_tensor(a["jl_hi"][g]), torch.as_tensor(a["jl_p"][g]))),
                 ("dm_p", lambda g: lt.damping(qd, torch.as_tensor(a["dm_p"][g]))),
                 ("vc_lim", lambda g: lt.velocity_cap(qd, torch.as_tensor(a["vc_lim"][g]),
                                                      torch.as_tensor(a["vc_p"][g]))),
                 ("ps_q", lambda g: lt.posture(q, qd, torch.as_tensor(a["ps_q"][g]), torch.as_tensor(a["ps_p"][g])))]
        for key, leaf in joint:
            for g in range(a[key].shape[0]):
                if en[k]:
                    fj, dj = leaf(g)
                    f, diag = f + fj, diag + dj
                k += 1
        M = M + torch.diag_embed(diag)
        for g in range(a["col_i"].shape[0]):
            if en[k]:
                f, M = self._collision(g, X, XD, J, JD, R, t, f, M)
            k += 1
        return f, M, X

    def _collision(self, g: int, X, XD, J, JD, R, t, f, M) -> tuple[Tensor, Tensor]:
        a = self._np
        shape, s0, ns, obj = (int(v) for v in a["col_i"][g])
        pts = torch.as_tensor(a["sph_pt"][s0:s0 + ns])
        rad = torch.as_tensor(a["sph_rad"][s0:s0 + ns])
        prm = torch.as_tensor(a["col_prm"][g])
        x, xd, Jp, jd = X[:, pts], XD[:, pts], J[:, pts], JD[:, pts]  # (B, S, ...)
        if obj:
            xo = ((x - t[:, None]) @ R)  # Rᵀ(x − t) per row
            d, go, curv = lt.obstacle_distance(shape, prm, xo, xd @ R)
            grad = go @ R.transpose(1, 2)
        else:
            d, grad, curv = lt.obstacle_distance(shape, prm, x, xd)
        sd = (grad * xd).sum(-1)
        h2 = (grad * jd).sum(-1) + curv
        fb, mb = lt.barrier(d - rad, sd, torch.as_tensor(a["col_bar"][g]))
        fb = fb - mb * h2
        jr = (grad[..., None] * Jp).sum(-2)  # (B, S, n)
        f = f + (jr * fb[..., None]).sum(1)
        M = M + torch.einsum("bs,bsi,bsj->bij", mb, jr, jr)
        return f, M

    def qdd(self, q: Tensor, qd: Tensor, R: Tensor, t: Tensor, enable=None) -> Tensor:
        """q̈ (B, n) rad/s² = M⁻¹f of the enabled leaves (M positive definite: the tests' and training's
        states; the engine falls back to a pseudo-inverse where it is not)."""
        return self.qdd_and_points(q, qd, R, t, enable)[0]

    def qdd_and_points(self, q: Tensor, qd: Tensor, R: Tensor, t: Tensor, enable=None) -> tuple[Tensor, Tensor]:
        """:meth:`qdd` and every point's position (B, P, 3) m at (q, q̇), base frame."""
        f, M, X = self.root_and_points(q, qd, R, t, enable)
        return torch.linalg.solve(M, f[..., None])[..., 0], X

    # ----------------------------------------------------------------------------------------- export

    def metric_arrays(self, g: int) -> dict:
        """Leaf g's metric in the stored layout of :func:`rmpcli.learn.metric.metric_to_arrays` (weights
        (out, in) float64; the shift and scale unchanged)."""
        params: list[Tensor] = [p for p in self.metrics[g].parameters()]
        layers = {f"{i:02d}": {"weight": params[2 * i].detach().numpy().T.copy(),
                               "bias": params[2 * i + 1].detach().numpy().copy()} for i in range(len(params) // 2)}
        return {"layers": layers, "shift": np.asarray(self._np["lrn_ms"][g]).copy(),
                "scale": np.asarray(float(self.lrn_f[g, 4]))}

    def warp_weights(self, g: int) -> np.ndarray:
        """Leaf g's warp weights (K, 3) m."""
        return self.warp_w[g].detach().numpy().copy()
