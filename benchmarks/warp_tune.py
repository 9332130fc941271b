"""Tried for issue 16 and not kept: fine-tune the residual warp's weights through rollouts of the leaf.

    python benchmarks/warp_tune.py RUN_DIR TASK [--updates 150] [--lr 3e-4] [--starts 2] [--window 1.2]
                                   [--patch COPY_DIR]

RUN_DIR: a run folder of ``rmp run task=TASK metric.warp.type=residual metric.loss=path`` with every
stage done. The residual warp (``rmpcli/learn/warp.py``) is fitted to carry each demo's start onto its
training start only. Here its weights W (K, m) (m, the subtask unit) are fine-tuned instead so that the
*mapped recorded demos* ψ(r_k) become integral curves of the leaf's field in the image, which is what
the robot would follow:

- **Windows.** ``--starts`` points per recorded demo r_k (relative to the mean end point), each
  ψ(r_k(τ_j)) rolled out by explicit Euler of ẋ = −M⁻¹∇Φ (``rmpcli.learn.path.shoot``, the path
  loss's rollouts: step 0.015 L, ``--window`` × L of arc length, L the mean demo length).
- **Loss.** The rolled-out points' mean distance to the polyline ψ(r_k) (differentiable in W through
  both the starts and the polyline), / L, plus 100 × mean relu(‖∇δ‖_F − 0.6)² at every third demo
  point (Frobenius ≥ spectral norm: a soft slope bound). δ(0) = 0 is kept by projecting W onto the
  anchor's null space, as the QP fit does.
- **Metric.** The metric is refitted by ``train_subtask`` exactly as ``rmp fit-metric`` does (same
  seed, so the same weights on the same machine) and held fixed.

Printed per subtask: the leaf alone, first order, rolled out from ψ(r_k(0)) in the image to 1.6 L and
mapped back by ψ⁻¹, DTW per point (mm, 250 arc-length points) to r_k, before and after; the warp
certificate (``rmpcli.learn.warp.certify``) of the tuned W; the fine-tune's time (s, one thread).
With ``--patch COPY_DIR`` the run folder is copied there with the tuned weights written into its
``metric.h5`` (its provenance is then no longer the config's: for measurement only), to be measured
with ``rmp build-tree/simulate/evaluate --run-dir COPY_DIR task=TASK metric.warp.type=residual
metric.loss=path --force``. Results: docs/benchmarks/warp.md ("Tuning the warp through rollouts").
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import h5py
import numpy as np
import torch

from rmpcli.config.compose import compose
from rmpcli.engine.warp import apply, inverse
from rmpcli.eval.curves import compare_paths
from rmpcli.io import read_artifact
from rmpcli.learn.metric import Adam
from rmpcli.learn.path import potential_grad, segment_distance, shoot
from rmpcli.learn.stored import load_potential
from rmpcli.learn.training import train_subtask
from rmpcli.learn.warp import certify
from rmpcli.stages.common import split

STEP = 0.015  # Euler step / L, as metric.path.step


def tune(run: Path, task: str, s: str, args: argparse.Namespace) -> tuple[np.ndarray, dict]:
    cfg = compose([f"task={task}", "metric.warp.type=residual", "metric.loss=path"])
    de = read_artifact(run / "01_preprocess/demos.h5", "demos")
    me = read_artifact(run / "04_fit_metric/metric.h5", "metric")
    pot = load_potential(read_artifact(run / "03_fit_potential/potential.h5", "potential"), s)
    sub = de.data["subtasks"][s]
    shift = np.asarray(sub["shift"])
    d = shift - shift.mean(axis=0)
    x, u, offsets = np.asarray(sub["x"]), np.asarray(sub["u"]), np.asarray(sub["offsets"])
    paths = split(x, offsets)
    real = [p + d[k] for k, p in enumerate(paths)]  # the recorded demos, relative to the mean end point (m)
    w = me.data["subtasks"][s]["warp"]
    C, W0, ell = np.asarray(w["centers"]), np.asarray(w["weights"]), float(w["length"])
    model, _, _ = train_subtask(s, x, u, offsets, pot, cfg.metric, int(cfg.seed), "m")
    L = float(np.mean([np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in paths]))
    f32 = torch.float32
    pc, pb, pt = (torch.as_tensor(a, dtype=f32) for a in (pot.centers, pot.biases, pot.tilt))

    def grad_fn(z: torch.Tensor) -> torch.Tensor:
        return potential_grad(z, pc, pb, pt, pot.sigma, pot.eta)

    def tracking(W: np.ndarray) -> np.ndarray:
        out = []
        with torch.no_grad():
            for r in real:
                z0 = apply(r[:1], C, W, ell)
                zs = shoot(model, torch.as_tensor(z0, dtype=f32), grad_fn, STEP * L, int(1.6 / STEP)).numpy()[:, 0]
                y = inverse(np.r_[z0, zs.astype(np.float64)], C, W, ell)
                out.append(1e3 * compare_paths(y, r, n=250)["dtw"] / 250)
        return np.asarray(out)

    Ct = torch.as_tensor(C, dtype=f32)
    anchor = torch.exp(-(Ct ** 2).sum(-1) / (2 * ell * ell))
    proj = torch.eye(len(anchor)) - torch.outer(anchor, anchor) / (anchor @ anchor)
    Wv = torch.nn.Parameter(torch.as_tensor(W0, dtype=f32).clone())
    longest = max(len(r) for r in real)
    R = torch.as_tensor(np.stack([np.r_[r, np.repeat(r[-1:], longest - len(r), 0)] for r in real]), dtype=f32)
    starts = [(k, int(i)) for k, r in enumerate(real)
              for i in np.unique(np.linspace(0, len(r) - 2, args.starts).round().astype(int))]
    owner = torch.as_tensor([k for k, _ in starts])
    pts = torch.as_tensor(np.concatenate(real)[::3], dtype=f32)
    n_steps = max(1, int(round(args.window / STEP)))

    def delta(Y: torch.Tensor, W: torch.Tensor) -> torch.Tensor:
        return torch.exp(-((Y[:, None, :] - Ct[None]) ** 2).sum(-1) / (2 * ell * ell)) @ W

    def slope_penalty(W: torch.Tensor) -> torch.Tensor:
        diff = pts[:, None, :] - Ct[None]
        k = torch.exp(-(diff ** 2).sum(-1) / (2 * ell * ell))
        G = -torch.einsum("bk,bki,kj->bji", k, diff, W) / (ell * ell)
        return 100.0 * torch.relu(torch.sqrt((G ** 2).sum((-1, -2)) + 1e-12) - 0.6).pow(2).mean()

    before = tracking(W0)
    opt = Adam([Wv], lr=args.lr)
    t0 = time.perf_counter()
    for _ in range(args.updates):
        opt.zero_grad()
        W = proj @ Wv
        Z = (R.reshape(-1, R.shape[-1]) + delta(R.reshape(-1, R.shape[-1]), W)).reshape(R.shape)
        roll = shoot(model, torch.stack([Z[k, i] for k, i in starts]), grad_fn, STEP * L, n_steps)
        own = Z[owner]
        loss = segment_distance(roll, own[:, :-1], own[:, 1:]).mean() / L + slope_penalty(W)
        loss.backward()
        opt.step()
    seconds = time.perf_counter() - t0
    W1 = (proj @ Wv).detach().double().numpy()
    after = tracking(W1)
    cert = certify(C, W1, ell, np.concatenate(real))
    return W1, {"before": before, "after": after, "certificate": cert, "seconds": seconds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("task")
    ap.add_argument("--updates", type=int, default=150)
    ap.add_argument("--lr", type=float, default=3e-4, help="Adam step on W (m)")
    ap.add_argument("--starts", type=int, default=2, help="windows per demo")
    ap.add_argument("--window", type=float, default=1.2, help="window arc length / L")
    ap.add_argument("--patch", type=Path, default=None, help="copy the run here with the tuned weights")
    args = ap.parse_args()
    torch.set_num_threads(1)
    learned = read_artifact(args.run / "04_fit_metric/metric.h5", "metric").attrs["subtasks"]
    tuned = {}
    print("| subtask | leaf alone, before (mm, per demo) | mean | after | mean | certificate ‖∇δ‖ | fine-tune (s) |")
    print("|---|---|---|---|---|---|---|")
    for s in learned:
        tuned[s], r = tune(args.run, args.task, s, args)
        c = r["certificate"]
        print(f"| {s} | {' '.join(f'{v:.1f}' for v in r['before'])} | {r['before'].mean():.1f} | "
              f"{' '.join(f'{v:.1f}' for v in r['after'])} | {r['after'].mean():.1f} | "
              f"{c['value']:.2f} ({'passed' if c['passed'] else 'FAILED'}, limit {c['limit']}) | {r['seconds']:.0f} |")
    if args.patch is not None:
        shutil.copytree(args.run, args.patch)
        with h5py.File(args.patch / "04_fit_metric/metric.h5", "r+") as f:
            for s, W in tuned.items():
                f[f"data/subtasks/{s}/warp/weights"][...] = W


if __name__ == "__main__":
    main()
