"""A differentiable copy of a compiled tree, in torch, for training the learned leaves through RMPflow: the
compiled engine's q̈ with the learned weights as parameters (:class:`TorchTree`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from rmpcli.engine.program import _ARRAYS, Program
from rmpcli.learn import learned_torch as lw
from rmpcli.learn import leaves_torch as lt

Tensor = torch.Tensor
_A = {name: i for i, name in enumerate(_ARRAYS)}


def _cross(a: Tensor, b: Tensor) -> Tensor:
    return torch.linalg.cross(a, b, dim=-1)


class TorchTree(nn.Module):
    """The tree of ``program`` in torch; float64.

    Built from a :class:`~rmpcli.engine.program.Program` (the arrays the compiled engine runs), it evaluates
    the same q̈ (the tests: to 1e-9 on random states, for every leaf type): forward kinematics of the chain,
    every leaf's natural RMP, the pullbacks and the resolve. The learned leaves' metric networks (and, with
    ``train_warp``, their warps' weights) are its parameters; everything else is a constant. Training only:
    every user call runs the compiled engine, with the weights :meth:`metric_arrays` exports.

    Shapes: ``q``, ``qd`` (B, n) rad, rad/s; object poses ``R`` (B, 3, 3), ``t`` (B, 3) m (T_base_object);
    q̈ (B, n) rad/s²; control points (B, P, 3) m, base frame.
    """

    def __init__(self, program: Program) -> None:
        super().__init__()
        self.program = program
        self.n = program.chain.n_joints
        arr = {k: np.asarray(program.arrays[_A[k]]) for k in _ARRAYS}
        self._np = arr

        def c(name: str, dtype: Any = torch.float64) -> Tensor:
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
            self.warp_w.append(nn.Parameter(ww, requires_grad=False))  # trained only on request (tree_fit)
        self.kinds = list(program.kinds)
        self.groups = self._groups()

    # ----------------------------------------------------------------------------------------- kinematics

    def fk(self, q: Tensor, qd: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Every point's x (B, P, 3) m, ẋ (B, P, 3), J (B, P, 3, n) m/rad, J̇q̇ (B, P, 3) m/s², base frame.

        The engine's closed form (:mod:`rmpcli.engine.kinematics`) on its chain: pytorch-kinematics parses the
        URDF's joint origins in float32, which alone leaves a relative q̈ error against the engine
        (``docs/benchmarks/tree_fit.md``); the tests check this FK against pytorch-kinematics and pybullet."""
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

    def _groups(self) -> list[dict]:
        """The learned leaves grouped by shape (metric layers, potential and warp centres), each group's constants
        stacked (:mod:`rmpcli.learn.learned_torch` evaluates a group at once)."""
        a, f = self._np, self.lrn_f
        by: dict[tuple, list[int]] = {}
        for g in range(a["lrn_i"].shape[0]):
            _, _, nc, l0, nl, hm, _, nk = (int(v) for v in a["lrn_i"][g])
            shapes = tuple(tuple(int(v) for v in row[:2]) for row in a["lrn_layers"][l0:l0 + nl]) if hm else ()
            by.setdefault((hm, shapes, nc, nk), []).append(g)
        out = []
        for (hm, _, nc, nk), gs in by.items():
            c0 = [int(a["lrn_i"][g, 1]) for g in gs]
            k0 = [int(a["lrn_i"][g, 6]) for g in gs]
            out.append({
                "leaves": gs, "points": [int(a["lrn_i"][g, 0]) for g in gs], "metric": bool(hm), "warp": nk > 0,
                "C": torch.as_tensor(np.stack([a["lrn_C"][c:c + nc] for c in c0])),
                "bias": torch.as_tensor(np.stack([a["lrn_b"][c:c + nc] for c in c0])),
                "tilt": torch.as_tensor(a["lrn_tilt"][gs]), "sigma": f[gs, 2], "eta": f[gs, 3],
                "shift": torch.as_tensor(a["lrn_ms"][gs]), "scale": f[gs, 4], "clamp": f[gs, 5], "eps": f[gs, 6],
                "off": f[gs, 7:10], "ell": f[gs, 10], "gain": f[gs, 0], "damp": f[gs, 1],
                "wc": torch.as_tensor(np.stack([a["lrn_wc"][k:k + nk] for k in k0])) if nk else None})
        return out

    def learned_rmps(self, grp: dict, X: Tensor, XD: Tensor, J: Tensor, JD: Tensor, R: Tensor, t: Tensor
                     ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """A group's leaf coordinates before any warp y (B, G, 3), and after it its task Jacobian (B, G, 3, n),
        f − M·J̇q̇ (B, G, 3) and M (B, G, 3, 3): what the pullback takes."""
        pts = grp["points"]
        y0 = torch.einsum("bji,bgj->bgi", R, X[:, pts] - t[:, None]) - grp["off"][None]  # Rᵀ(x − t) − shift
        yd = torch.einsum("bji,bgj->bgi", R, XD[:, pts])
        Jy = torch.einsum("bji,bgjn->bgin", R, J[:, pts])
        hh = torch.einsum("bji,bgj->bgi", R, JD[:, pts])
        y = y0
        if grp["warp"]:
            W = torch.stack([self.warp_w[g] for g in grp["leaves"]])
            y, yd, Jy, hh = lw.warp(y, yd, Jy, hh, grp["wc"], W, grp["ell"])
        grad = lw.potential_grad(y, grp["C"], grp["bias"], grp["tilt"], grp["sigma"], grp["eta"])
        gain, damp = grp["gain"][None, :, None], grp["damp"][None, :, None]
        if grp["metric"]:
            ps = [list(self.metrics[g].parameters()) for g in grp["leaves"]]
            layers = [(torch.stack([p[2 * li] for p in ps]), torch.stack([p[2 * li + 1] for p in ps]))
                      for li in range(len(ps[0]) // 2)]
            L, xi = lw.metric(y, yd, layers, grp["shift"], grp["scale"], grp["clamp"], grp["eps"])
            M = L @ L.transpose(-1, -2)
            f = -(gain * grad + xi) - damp * (M @ yd[..., None])[..., 0]
        else:
            M = torch.eye(3, dtype=y.dtype).expand(*y.shape[:2], 3, 3)
            f = -gain * grad - damp * yd
        return y0, Jy, f - (M @ hh[..., None])[..., 0], M

    # ----------------------------------------------------------------------------------------- the root

    def root(self, q: Tensor, qd: Tensor, R: Tensor, t: Tensor, enable: Any = None) -> tuple[Tensor, Tensor]:
        """Root f (B, n), M (B, n, n) of the enabled leaves (``enable`` (n_leaves,) bool, None = all)."""
        f, M, _ = self.root_and_points(q, qd, R, t, enable)
        return f, M

    def root_and_points(self, q: Tensor, qd: Tensor, R: Tensor, t: Tensor,
                        enable: Any = None) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`root` and every point's position (B, P, 3) m, base frame (the forward kinematics it used)."""
        a = self._np
        en = np.ones(len(self.kinds), bool) if enable is None else np.asarray(enable, bool)
        X, XD, J, JD = self.fk(q, qd)
        B, n = q.shape
        f = torch.zeros(B, n, dtype=q.dtype)
        M = torch.zeros(B, n, n, dtype=q.dtype)
        diag = torch.zeros(B, n, dtype=q.dtype)
        for grp in self.groups:
            on = torch.as_tensor(en[grp["leaves"]], dtype=q.dtype)  # learned leaves come first in the global order
            if not bool(on.any()):
                continue
            _, Jy, fl, Ml = self.learned_rmps(grp, X, XD, J, JD, R, t)
            f = f + torch.einsum("g,bgin,bgi->bn", on, Jy, fl)
            M = M + torch.einsum("g,bgin,bgij,bgjm->bnm", on, Jy, Ml, Jy)
        k = a["lrn_i"].shape[0]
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
                inc = self._collision(g, (X, XD, J, JD), R, t)
                if inc is not None:
                    f, M = f + inc[0], M + inc[1]
            k += 1
        return f, M, X

    def _collision(self, g: int, kin: tuple[Tensor, Tensor, Tensor, Tensor], R: Tensor, t: Tensor
                   ) -> tuple[Tensor, Tensor] | None:
        """Collision leaf ``g``'s pulled-back (f (B, n), M (B, n, n)), or None where no sphere is within its active
        distance (both exactly 0). ``kin`` the forward kinematics (X, Ẋ, J, J̇q̇) of :meth:`fk`; ``R`` (B, 3, 3),
        ``t`` (B, 3) m the object pose."""
        X, XD, J, JD = kin
        a = self._np
        shape, s0, ns, obj = (int(v) for v in a["col_i"][g])
        pts = torch.as_tensor(a["sph_pt"][s0:s0 + ns])
        rad = torch.as_tensor(a["sph_rad"][s0:s0 + ns])
        prm = torch.as_tensor(a["col_prm"][g])
        x, xd, Jp, jd = X[:, pts], XD[:, pts], J[:, pts], JD[:, pts]  # (B, S, ...)
        bar = torch.as_tensor(a["col_bar"][g])

        def distance(x: Tensor, xd: Tensor) -> tuple[Tensor, Tensor, Tensor]:
            if obj:  # Rᵀ(x − t) per row; the gradient rotated back
                d, go, curv = lt.obstacle_distance(shape, prm, (x - t[:, None]) @ R, xd @ R)
                return d, go @ R.transpose(1, 2), curv
            return lt.obstacle_distance(shape, prm, x, xd)

        with torch.no_grad():  # no sphere within the active distance: the barrier's f and M are exactly 0
            if not bool(((distance(x, xd)[0] - rad) < bar[lt.BAR_DA]).any()):
                return None
        d, grad, curv = distance(x, xd)
        sd = (grad * xd).sum(-1)
        h2 = (grad * jd).sum(-1) + curv
        fb, mb = lt.barrier(d - rad, sd, bar)
        fb = fb - mb * h2
        jr = (grad[..., None] * Jp).sum(-2)  # (B, S, n)
        return (jr * fb[..., None]).sum(1), torch.einsum("bs,bsi,bsj->bij", mb, jr, jr)

    def qdd(self, q: Tensor, qd: Tensor, R: Tensor, t: Tensor, enable: Any = None) -> Tensor:
        """q̈ (B, n) rad/s² = M⁻¹f of the enabled leaves (M positive definite: the tests' and training's
        states; the engine falls back to a pseudo-inverse where it is not)."""
        return self.qdd_and_points(q, qd, R, t, enable)[0]

    def qdd_and_points(self, q: Tensor, qd: Tensor, R: Tensor, t: Tensor, enable: Any = None) -> tuple[Tensor, Tensor]:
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
