"""The learned Riemannian metric M(y) = L(y) L(y)ᵀ (docs/method.md §3) and its curvature term ξ_M (eq. 2).

Network and packed layout: :class:`MetricPack`; the passes: :func:`metric_block`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rmpcli.engine._jit import fastjit, njit


class MetricNet(NamedTuple):
    """One metric's packed arrays as the kernels take them (layout: :class:`MetricPack`)."""

    w: np.ndarray  # (W,) float64
    layers: np.ndarray  # (L, 4) int64
    shift: np.ndarray  # (m,) subtask units
    scale: float  # subtask units
    clamp: float  # dimensionless
    eps: float  # dimensionless


@dataclass
class MetricPack:
    """One metric's packed arrays.

    Network (the one :class:`rmpcli.learn.metric.CholeskyMetric` trains): y -> z = clamp((y − shift)
    /scale, ±clamp) -> [Linear -> ReLU]* -> Linear -> m + m(m−1)/2 outputs o; L's diagonal is
    |o_i| + eps (i < m), its strictly lower entries o_{m+k} in row-major order (1,0), (2,0), (2,1), …
    (``torch.tril_indices(m, m, -1)``). ``y`` (m,) subtask units, ``yd`` (m,) units/s.

    Packed weights: one float64 buffer ``w`` with, per layer, Wᵀ (n_in, n_out)
    row-major and the bias (n_out,); ``layers`` (L, 4) int rows [n_in, n_out, offset of Wᵀ, offset of
    the bias]; ``shift`` (m,), ``scale``, ``clamp``, ``eps``. With Wᵀ's rows contiguous, the forward
    pass adds one row per *live* input (a ReLU unit that is off contributes nothing and is skipped)
    and the reverse pass computes one dot product per live input.
    """

    w: np.ndarray  # (W,) float64
    layers: np.ndarray  # (L, 4) int64
    shift: np.ndarray  # (m,) subtask units
    scale: float  # subtask units
    clamp: float  # dimensionless
    eps: float  # dimensionless

    @property
    def dim(self) -> int:
        return int(self.shift.shape[0])

    @property
    def net(self) -> MetricNet:
        """These arrays as the kernels take them."""
        return MetricNet(self.w, self.layers, self.shift, self.scale, self.clamp, self.eps)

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
        return metric_batch(Y, np.zeros_like(Y), self.net, False)[0]

    def M(self, Y: np.ndarray) -> np.ndarray:
        """M = L Lᵀ (B, m, m)."""
        low = self.L(Y)
        return low @ low.transpose(0, 2, 1)

    def L_xi(self, Y: np.ndarray, YD: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """L (B, m, m) and ξ_M (B, m) at the rows of Y, YD (B, m)."""
        Y = np.ascontiguousarray(Y, dtype=np.float64).reshape(-1, self.dim)
        YD = np.ascontiguousarray(YD, dtype=np.float64).reshape(Y.shape)
        return metric_batch(Y, YD, self.net, True)


@fastjit
def _layer(w: np.ndarray, wto: int, n_in: int, n_out: int, h: np.ndarray, t: np.ndarray, hn: np.ndarray,
           tn: np.ndarray) -> None:
    """hn = Wh, tn = Wt, one row of Wᵀ (at ``wto``) per input that is not zero in both. The 2-D
    view lets LLVM prove the indices non-negative and vectorise the row updates."""
    WT = w[wto:wto + n_in * n_out].reshape((n_in, n_out))
    for i in range(n_out):
        hn[i] = 0.0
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
def _back(w: np.ndarray, wto: int, n_in: int, n_out: int, g: np.ndarray, gin: np.ndarray, live: np.ndarray) -> None:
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


# Rows per BLAS product: OpenBLAS runs a dgemm of M·N·K ≤ 65536 · GEMM_MULTITHREAD_THRESHOLD (4 in
# every release build, scipy's included) on the calling thread, so blocks are cut to stay at or below
# it: a call never wakes a BLAS worker thread (tested by CPU time per thread).
_GEMM_ONE_THREAD = 262144
# Below this many rows the per-row loops (which skip the ReLU units that are off) beat a BLAS call.
_MIN_GEMM_ROWS = 4


@njit
def _block_rows(layers: np.ndarray, nb: int) -> int:
    """Rows of one BLAS product: the forward pass multiplies 2·rows (values and rates) at once."""
    big = 1
    for li in range(layers.shape[0]):
        big = max(big, layers[li, 0] * layers[li, 1])
    return max(1, min(nb, _GEMM_ONE_THREAD // (2 * big)))


@njit
def metric_block(Y: np.ndarray, YD: np.ndarray, net: MetricNet, want_xi: bool, L: np.ndarray,
                 XI: np.ndarray) -> None:
    """L (B, m, m) and, if ``want_xi``, ξ_M (B, m) at the rows of Y, YD (B, m) (network: :class:`MetricPack`).

    One forward pass carrying the values and their rate along ẏ and one reverse pass (a vector–Jacobian
    product) give L (m, m) lower triangular and, with ``want_xi``, ξ_M = Ṁẏ − ½ ∇_y(ẏᵀMẏ) (eq. 2), where
    Ṁẏ = L̇(Lᵀẏ) + L(L̇ᵀẏ) and ½∇_y|Lᵀẏ|² = J_oᵀ c with c_o = s_o ẏ_i (Lᵀẏ)_j for the output o that is L_ij
    (s_o the sign of a diagonal output, 1 off the diagonal). ReLU makes L piecewise linear in y, so this is
    exact between kinks. Cost and the alternatives measured: docs/benchmarks/performance.md.

    Each layer is one matrix product over the rows: through BLAS (numba's ``np.dot``) in blocks of
    :func:`_block_rows` rows, or, for fewer than ``_MIN_GEMM_ROWS`` rows, row by row with the off
    units skipped (the same product, summed in another order)."""
    b, m = Y.shape
    step = _block_rows(net.layers, b)
    for r0 in range(0, b, step):
        r1 = min(b, r0 + step)
        _metric_rows(Y[r0:r1], YD[r0:r1], net, want_xi, L[r0:r1], XI[r0:r1])


@njit
def _metric_rows(Y: np.ndarray, YD: np.ndarray, net: MetricNet, want_xi: bool, L: np.ndarray,
                 XI: np.ndarray) -> None:
    """:func:`metric_block` for one block of nb rows: the forward pass (values and rates along ẏ),
    L and the reverse pass's seed per row (:func:`_factor`), the reverse pass (with ``want_xi``)."""
    w, layers, shift, scale, clamp = net.w, net.layers, net.shift, net.scale, net.clamp
    nb, m = Y.shape
    nl = layers.shape[0]
    hmax = m
    for li in range(nl):
        hmax = max(hmax, layers[li, 1])
    gemm = nb >= _MIN_GEMM_ROWS
    # H: rows [0, nb) the layer's values h, rows [nb, 2nb) their rates t along ẏ
    H = np.empty((2 * nb, m))
    live = np.empty((nl, nb, hmax))  # live[0]: the input clamp's derivative; live[li]: layer li−1's ReLU
    for r in range(nb):
        for i in range(m):
            z = (Y[r, i] - shift[i]) / scale
            live[0, r, i] = 1.0 if abs(z) < clamp else 0.0
            H[r, i] = min(max(z, -clamp), clamp)
            H[nb + r, i] = live[0, r, i] * YD[r, i] / scale
    for li in range(nl):
        n_in, n_out, wto, bo = layers[li, 0], layers[li, 1], layers[li, 2], layers[li, 3]
        WT = w[wto:wto + n_in * n_out].reshape((n_in, n_out))
        if gemm:
            Hn = np.dot(H, WT)
        else:
            Hn = np.empty((2 * nb, n_out))
            for r in range(nb):
                _layer(w, wto, n_in, n_out, H[r], H[nb + r], Hn[r], Hn[nb + r])
        for r in range(nb):
            for i in range(n_out):
                Hn[r, i] += w[bo + i]
        if li < nl - 1:
            for r in range(nb):
                for i in range(n_out):
                    if Hn[r, i] > 0.0:
                        live[li + 1, r, i] = 1.0
                    else:
                        live[li + 1, r, i] = 0.0
                        Hn[r, i] = 0.0
                        Hn[nb + r, i] = 0.0
        H = Hn
    G = np.empty((nb, layers[nl - 1, 1]))  # the reverse pass's seed: ½∂|Lᵀẏ|²/∂o per output o
    _factor(H, YD, net.eps, want_xi, L, XI, G)
    if not want_xi:
        return
    for li in range(nl - 1, -1, -1):
        n_in, n_out, wto = layers[li, 0], layers[li, 1], layers[li, 2]
        WT = w[wto:wto + n_in * n_out].reshape((n_in, n_out))
        if gemm:
            Gin = np.dot(G, WT.T)
            for r in range(nb):
                for j in range(n_in):
                    Gin[r, j] *= live[li, r, j]
        else:
            Gin = np.empty((nb, n_in))
            for r in range(nb):
                _back(w, wto, n_in, n_out, G[r], Gin[r], live[li, r])
        G = Gin
    for r in range(nb):
        for i in range(m):
            XI[r, i] -= G[r, i] / scale  # G already carries the clamp's derivative (live[0])


@njit
def _factor(H: np.ndarray, YD: np.ndarray, eps: float, want_xi: bool, L: np.ndarray, XI: np.ndarray,
            G: np.ndarray) -> None:
    """Per row r of the network's outputs H (2nb, n_o) (values, then rates): L[r] (m, m) and, with ``want_xi``,
    Ṁẏ into XI[r] (m,) and the reverse pass's seed G[r] (n_o,) (see :func:`metric_block`)."""
    nb, m = YD.shape
    Ld = np.empty((m, m))  # L̇
    u = np.empty(m)  # Lᵀẏ
    u2 = np.empty(m)  # L̇ᵀẏ
    for r in range(nb):
        Lr = L[r]
        Lr[:, :] = 0.0
        Ld[:, :] = 0.0
        for i in range(m):
            o = H[r, i]
            sg = 1.0 if o > 0.0 else (-1.0 if o < 0.0 else 0.0)
            Lr[i, i] = abs(o) + eps
            Ld[i, i] = sg * H[nb + r, i]
            G[r, i] = sg
        k = m
        for i in range(1, m):
            for c in range(i):
                Lr[i, c] = H[r, k]
                Ld[i, c] = H[nb + r, k]
                k += 1
        if not want_xi:
            continue
        yd = YD[r]
        for j in range(m):
            u[j] = 0.0
            u2[j] = 0.0
            for i in range(m):
                u[j] += Lr[i, j] * yd[i]
                u2[j] += Ld[i, j] * yd[i]
        for i in range(m):
            s = 0.0
            for j in range(m):
                s += Ld[i, j] * u[j] + Lr[i, j] * u2[j]
            XI[r, i] = s
        for i in range(m):
            G[r, i] *= yd[i] * u[i]
        k = m
        for i in range(1, m):
            for c in range(i):
                G[r, k] = yd[i] * u[c]
                k += 1


@njit
def metric_row(y: np.ndarray, yd: np.ndarray, net: MetricNet, want_xi: bool, L: np.ndarray, xi: np.ndarray) -> None:
    """:func:`metric_block` at one state: L (m, m), ξ_M (m,)."""
    m = y.shape[0]
    _metric_rows(y.reshape((1, m)), yd.reshape((1, m)), net, want_xi, L.reshape((1, m, m)), xi.reshape((1, m)))


@njit
def metric_batch(Y: np.ndarray, YD: np.ndarray, net: MetricNet, want_xi: bool) -> tuple[np.ndarray, np.ndarray]:
    """L (B, m, m) and ξ_M (B, m) (zero without ``want_xi``) at the rows of Y, YD (B, m)."""
    b, m = Y.shape
    L = np.zeros((b, m, m))
    XI = np.zeros((b, m))
    metric_block(Y, YD, net, want_xi, L, XI)
    return L, XI
