"""Where a warped run's remaining path error comes from, per rollout (``metric.warp.type=residual`` runs).

    python benchmarks/warp_decomposition.py RUN_DIR [RUN_DIR ...]

For each rollout r from demo k's start and each control point, DTW per point (mm, 250 arc-length
points, rmpcli.eval.curves.compare_paths) between:

- **robot**: the rolled-out path x and the recorded demo r_k (relative to the mean end point: what
  ``rmp evaluate`` reports, against the nearest demo there, here against demo k);
- **leaf, in the image**: ψ(x) and the training-frame demo s_k (how well the learned leaf tracked the
  demo it learned from, where it sees the world);
- **warp floor**: ψ⁻¹(s_k) and r_k (where a perfect leaf would take the robot, against the demo:
  the error the warp alone leaves; 0 only if ψ carried r_k exactly onto s_k, which the demos'
  crossings and the fade of the end offsets rule out);
- **robot vs that**: x and ψ⁻¹(s_k).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from rmpcli.engine.warp import apply, inverse
from rmpcli.eval.curves import compare_paths
from rmpcli.io import read_artifact
from rmpcli.io.ragged import split


def decompose(run: Path) -> dict[str, np.ndarray]:
    ro = read_artifact(run / "06_simulate/rollouts.h5", "rollouts")
    de = read_artifact(run / "01_preprocess/demos.h5", "demos")
    me = read_artifact(run / "04_fit_metric/metric.h5", "metric")
    out = {}
    for s in ro.attrs["learned"]:
        sub = de.data["subtasks"][s]
        shift = np.asarray(sub["shift"])
        d = shift - shift.mean(axis=0)
        paths = split(np.asarray(sub["x"]), np.asarray(sub["offsets"]))
        w = me.data["subtasks"][s]["warp"]
        C, W, ell = np.asarray(w["centers"]), np.asarray(w["weights"]), float(w["length"])
        X = np.asarray(ro.data["subtasks"][s]["x"])
        rows = []
        for r, k in enumerate(np.asarray(ro.data["demo_index"])):
            x = X[r][np.isfinite(X[r]).all(axis=1)]
            real, train = paths[k] + d[k], paths[k]
            target = inverse(train, C, W, ell)

            def dtw(a, b):
                return 1e3 * compare_paths(a, b, n=250)["dtw"] / 250

            rows.append([dtw(x, real), dtw(apply(x, C, W, ell), train), dtw(target, real), dtw(x, target)])
        out[s] = np.asarray(rows)
    return out


def main() -> None:
    for arg in sys.argv[1:]:
        print(f"## {arg}\n\n| point | rollout | robot | leaf, in the image | warp floor | robot vs that |")
        print("|---|---|---|---|---|---|")
        for s, rows in decompose(Path(arg)).items():
            for r, v in enumerate(rows):
                print(f"| {s} | {r} | " + " | ".join(f"{x:.1f}" for x in v) + " |")
            print(f"| {s} | mean | " + " | ".join(f"{x:.1f}" for x in rows.mean(axis=0)) + " |")
        print()


if __name__ == "__main__":
    main()
