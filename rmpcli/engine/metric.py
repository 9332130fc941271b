"""The learned Riemannian metric M(y) = L(y) L(y)ᵀ (METHOD.md §3) and its curvature term ξ_M.

Network (the one :class:`rmpcli.learn.metric.CholeskyMetric` trains): y -> z = clamp((y − shift)
/scale, ±clamp) -> [Linear -> ReLU]* -> Linear -> m + m(m−1)/2 outputs o; L's diagonal is
|o_i| + eps (i < m), its strictly lower entries o_{m+k} in row-major order (1,0), (2,0), (2,1), …
(``torch.tril_indices(m, m, -1)``). ``y`` (m,) subtask units, ``yd`` (m,) units/s.

Packed weights (:class:`MetricPack`): one float64 buffer ``w`` with, per layer, Wᵀ (n_in, n_out)
row-major and the bias (n_out,); ``layers`` (L, 4) int rows [n_in, n_out, offset of Wᵀ, offset of
the bias]; ``shift`` (m,), ``scale``, ``clamp``, ``eps``. With Wᵀ's rows contiguous, the forward
pass adds one row per *live* input (a ReLU unit that is off contributes nothing and is skipped,
about half of them) and the reverse pass computes one dot product per live input.

:func:`metric_row` computes, in one forward pass carrying the values and their rate along ẏ
and one reverse pass (a vector–Jacobian product):

- L (m, m) lower triangular and, with ``want_xi``,
- ξ_M = Ṁẏ − ½ ∇_y(ẏᵀMẏ) (eq. 2), where Ṁẏ = L̇(Lᵀẏ) + L(L̇ᵀẏ) and ½∇_y|Lᵀẏ|² = J_oᵀ c with
  c_o = s_o ẏ_i (Lᵀẏ)_j for the output o that is L_ij (s_o the sign of a diagonal output, 1
  off the diagonal). ReLU makes L piecewise linear in y, so this is exact between kinks.

Cost: for the 3→128→64→6 network at most ~24k multiply-adds (forward with one tangent, then
reverse), about half of it skipped with the ReLU units that are off; the loops are vectorised (a
forward pass with all m Jacobian columns instead, 32k multiply-adds, measured 1.4x slower).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmpcli.engine._jit import fastjit, njit


@dataclass
class MetricPack:
    """One metric's packed arrays (see the module doc)."""

    w: np.ndarray  # (W,) float64
    layers: np.ndarray  # (L, 4) int64
    shift: np.ndarray  # (m,) subtask units
    scale: float  # subtask units
    clamp: float  # dimensionless
    eps: float  # dimensionless

    @property
    def dim(self) -> int:
        return int(self.shift.shape[0])

    @classmethod
    def from_arrays(cls, arch: dict, arrays: dict) -> MetricPack:
        """From the ``metric_to_arrays`` layout stored in metric.h5 / policy.h5 (weights (out, in))."""
        names = sorted(arrays["layers"])
        hidden = list(arch["hidden"])
        if len(names) != len(hidden) + 1:
            raise ValueError(f"metric has {len(names)} layers, architecture says {len(hidden) + 1}")
        if arch.get("activation", "relu") != "relu" or arch.get("diag", "abs_plus_eps") != "abs_plus_eps":
            raise ValueError(f"metric architecture {arch} is not the engine's (relu, abs_plus_eps)")
        chunks, rows, off = [], [], 0
        for name in names:
            W = np.asarray(arrays["layers"][name]["weight"], dtype=np.float64)
            b = np.asarray(arrays["layers"][name]["bias"], dtype=np.float64).reshape(-1)
            n_out, n_in = W.shape
            rows.append((n_in, n_out, off, off + n_in * n_out))
            chunks += [np.ascontiguousarray(W.T).reshape(-1), b]
            off += n_in * n_out + n_out
        m = int(arch["dim"])
        if rows[0][0] != m or rows[-1][1] != m + m * (m - 1) // 2:
            raise ValueError(f"metric layers {rows} do not fit a {m}-D Cholesky factor")
        return cls(np.concatenate(chunks), np.asarray(rows, dtype=np.int64),
                   np.asarray(arrays["shift"], dtype=np.float64).reshape(m), float(np.asarray(arrays["scale"])),
                   float(arch["input_clamp"]), float(arch["eps"]))

    def L(self, Y: np.ndarray) -> np.ndarray:
        """L (B, m, m) at the rows of Y (B, m)."""
        Y = np.ascontiguousarray(Y, dtype=np.float64).reshape(-1, self.dim)
        return metric_batch(Y, np.zeros_like(Y), self.w, self.layers, self.shift, self.scale, self.clamp,
                            self.eps, False)[0]

    def M(self, Y: np.ndarray) -> np.ndarray:
        """M = L Lᵀ (B, m, m)."""
        low = self.L(Y)
        return low @ low.transpose(0, 2, 1)

    def L_xi(self, Y: np.ndarray, YD: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """L (B, m, m) and ξ_M (B, m) at the rows of Y, YD (B, m)."""
        Y = np.ascontiguousarray(Y, dtype=np.float64).reshape(-1, self.dim)
        YD = np.ascontiguousarray(YD, dtype=np.float64).reshape(Y.shape)
        return metric_batch(Y, YD, self.w, self.layers, self.shift, self.scale, self.clamp, self.eps, True)


@fastjit
def _layer(w, wto, bo, n_in, n_out, h, t, hn, tn) -> None:
    """hn = Wh + b, tn = Wt, one row of Wᵀ (at ``wto``) per input that is not zero in both. The 2-D
    view lets LLVM prove the indices non-negative and vectorise the row updates."""
    WT = w[wto:wto + n_in * n_out].reshape((n_in, n_out))
    b = w[bo:bo + n_out]
    for i in range(n_out):
        hn[i] = b[i]
        tn[i] = 0.0
    for j in range(n_in):
        hj = h[j]
        tj = t[j]
        if hj == 0.0 and tj == 0.0:
            continue
        for i in range(n_out):
            hn[i] += WT[j, i] * hj
            tn[i] += WT[j, i] * tj


@fastjit
def _back(w, wto, n_in, n_out, g, gin, live) -> None:
    """gin = (Wᵀ g) ⊙ live: a dot product per input j with live[j] ≠ 0, zero for the others."""
    WT = w[wto:wto + n_in * n_out].reshape((n_in, n_out))
    for j in range(n_in):
        if live[j] == 0.0:
            gin[j] = 0.0
            continue
        s = 0.0
        for i in range(n_out):
            s += WT[j, i] * g[i]
        gin[j] = s * live[j]


@njit
def metric_row(y, yd, w, layers, shift, scale, clamp, eps, want_xi, L, xi) -> None:
    """L (m, m) and, if ``want_xi``, ξ_M (m,) at (y, ẏ) (see the module doc)."""
    m = y.shape[0]
    nl = layers.shape[0]
    hmax = m
    for li in range(nl):
        hmax = max(hmax, layers[li, 1])
    buf = np.zeros((6, hmax))  # h, t, hn, tn, g, gin
    h, t, hn, tn = buf[0], buf[1], buf[2], buf[3]
    masks = np.empty((nl, hmax))
    inm = np.empty(m)
    for i in range(m):
        z = (y[i] - shift[i]) / scale
        inm[i] = 1.0 if abs(z) < clamp else 0.0
        h[i] = min(max(z, -clamp), clamp)
        t[i] = inm[i] * yd[i] / scale
    for li in range(nl):
        n_in, n_out, wto, bo = layers[li, 0], layers[li, 1], layers[li, 2], layers[li, 3]
        _layer(w, wto, bo, n_in, n_out, h, t, hn, tn)
        if li < nl - 1:
            for i in range(n_out):
                if hn[i] > 0.0:
                    masks[li, i] = 1.0
                else:
                    masks[li, i] = 0.0
                    hn[i] = 0.0
                    tn[i] = 0.0
        h, hn = hn, h
        t, tn = tn, t
    n_o = layers[nl - 1, 1]
    sgn = np.ones(n_o)
    L[:, :] = 0.0
    Ld = np.zeros((m, m))
    for i in range(m):
        o = h[i]
        sgn[i] = 1.0 if o > 0.0 else (-1.0 if o < 0.0 else 0.0)
        L[i, i] = abs(o) + eps
        Ld[i, i] = sgn[i] * t[i]
    k = m
    for r in range(1, m):
        for c in range(r):
            L[r, c] = h[k]
            Ld[r, c] = t[k]
            k += 1
    if not want_xi:
        return
    u = np.zeros(m)  # Lᵀẏ
    u2 = np.zeros(m)  # L̇ᵀẏ
    for j in range(m):
        for i in range(m):
            u[j] += L[i, j] * yd[i]
            u2[j] += Ld[i, j] * yd[i]
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += Ld[i, j] * u[j] + L[i, j] * u2[j]
        xi[i] = s
    g, gin = buf[4], buf[5]
    for i in range(m):
        g[i] = sgn[i] * yd[i] * u[i]
    k = m
    for r in range(1, m):
        for c in range(r):
            g[k] = yd[r] * u[c]
            k += 1
    for li in range(nl - 1, -1, -1):
        n_in, n_out, wto = layers[li, 0], layers[li, 1], layers[li, 2]
        _back(w, wto, n_in, n_out, g, gin, masks[li - 1] if li > 0 else inm)
        g, gin = gin, g
    for i in range(m):
        xi[i] -= g[i] / scale  # g already carries the clamp's derivative (inm)


@njit
def metric_batch(Y, YD, w, layers, shift, scale, clamp, eps, want_xi):
    b, m = Y.shape
    L = np.zeros((b, m, m))
    XI = np.zeros((b, m))
    for r in range(b):
        metric_row(Y[r], YD[r], w, layers, shift, scale, clamp, eps, want_xi, L[r], XI[r])
    return L, XI
