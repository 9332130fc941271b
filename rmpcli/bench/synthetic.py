"""A drawer-sized policy without a run folder, for benchmarks and tests (:func:`synthetic_policy`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from rmpcli.policy import LearnedParts, Policy

#: nominal Panda configuration (rad), the "ready" pose the synthetic object is placed around
READY_Q = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
#: the drawer_obstacle tree's pole (base frame, m)
POLE = {"shape": "cylinder", "center": [0.70, -0.15, 0.25], "axis": [1.0, 0.0, 0.0], "radius": 0.04,
        "half_length": 0.10}


class SyntheticMetric(NamedTuple):
    """A randomly initialised :class:`~rmpcli.learn.metric.CholeskyMetric` for :func:`synthetic_learned_parts`."""

    hidden: tuple[int, ...] = (128, 64)  # the hidden layers' widths
    gain: float = 10.0  # the last layer's weights are scaled by this, so that M(x) is far from the identity


def synthetic_learned_parts(start: np.ndarray, *, n_centers: int = 200,
                            metric: SyntheticMetric | None = SyntheticMetric(), sigma: float = 0.01, eta: float = 100.0,
                            seed: int = 0, goal_shift: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)) -> LearnedParts:
    """One learned leaf's arrays (:class:`rmpcli.policy.LearnedParts`) without a fit.

    Centres (T, 3) m along a bent curve from ``start`` (3,) m (subtask frame) to the goal at the
    origin; biases (T,) the remaining path length (monotone, 0 at the goal); a small random tilt;
    ``sigma`` m, ``eta`` 1/m; gain = 10 /s · 0.1 m/s, damping 10 /s; ``goal_shift`` (3,) m. ``metric``: a
    randomly initialised :class:`~rmpcli.learn.metric.CholeskyMetric` (normalised to the centres, see
    :class:`SyntheticMetric`); None: the identity metric.
    """
    from rmpcli.learn.metric import CholeskyMetric, metric_to_arrays
    from rmpcli.policy import LearnedParts

    rng = np.random.default_rng(seed)
    start = np.asarray(start, dtype=np.float64)
    s = np.linspace(0.0, 1.0, n_centers)[:, None]
    bend = np.cross(start, [0.0, 0.0, 1.0]) + 1e-3
    bend = 0.3 * np.linalg.norm(start) * bend / np.linalg.norm(bend)
    centers = (1.0 - s) * start + np.sin(np.pi * s) * bend  # (T, 3), ends at the origin
    seg = np.linalg.norm(np.diff(centers, axis=0), axis=1)
    biases = np.r_[np.cumsum(seg[::-1])[::-1], 0.0]  # (T,) remaining length, m
    tilt = 1e-3 * rng.normal(size=3)
    arch: dict = {"type": "identity"}
    arrays = None
    if metric is not None:
        import torch

        torch.manual_seed(seed)
        shift = centers.mean(0)
        model = CholeskyMetric(3, metric.hidden, 1e-3, shift, float(np.abs(centers - shift).max()))
        with torch.no_grad():
            model.layers[-1].weight.mul_(metric.gain)
        arch, arrays = model.architecture(), metric_to_arrays(model)
    return LearnedParts(centers=centers, biases=biases, tilt=tilt, sigma=sigma, eta=eta, metric_arch=arch,
                        metric_arrays=arrays, gain=1.0, damping=10.0, goal_shift=np.asarray(goal_shift, float))


def synthetic_warp(centers: np.ndarray, *, n: int = 20, length: float = 0.05, slope: float = 0.5,
                   seed: int = 0) -> dict:
    """A residual warp (:mod:`rmpcli.engine.warp`) around a leaf's centres (T, 3) m: ``n`` RBF
    centres among them, random weights scaled so that the largest ‖∇δ‖₂ on the points and around
    them is ``slope`` (< 1: invertible)."""
    from rmpcli.engine.warp import max_slope

    rng = np.random.default_rng(seed)
    C = np.ascontiguousarray(centers[np.linspace(0, len(centers) - 1, n).astype(int)])
    W = rng.normal(size=(n, 3))
    probe = np.ascontiguousarray(np.concatenate([centers, centers + rng.normal(0.0, length, centers.shape)]))
    W *= slope / max_slope(probe, C, np.ascontiguousarray(W), length)
    return {"centers": C, "weights": np.ascontiguousarray(W), "length": np.float64(length)}


def synthetic_policy(*, n_centers: int = 200, hidden: tuple[int, ...] = (128, 64), obstacles: dict | None = None,
                     extra_leaves: dict | None = None, identity_metric: tuple[str, ...] = (), seed: int = 0,
                     warp: bool = False) -> Policy:
    """The drawer-sized policy (:func:`rmpcli.policy.build_policy`) without a run folder.

    Leaves: learned ``gripper``, ``finger_left``, ``finger_right`` (names in ``identity_metric``
    get M = I), ``joint_limits``, one ``collision`` leaf per obstacle (default: the drawer pole
    cylinder; ``obstacles`` name -> spec replaces it), ``damping``, plus ``extra_leaves`` (spec
    entries). The default object pose places each control point at the start of its curve at
    the Panda's ready pose (object frame rotated 30° about z). ``warp``: each learned leaf gets a
    :func:`synthetic_warp`.

    The tree of the drawer task (3 learned leaves with 200 centres each and the default 128-64 Cholesky
    metric, 7 joint limits, 1 cylinder obstacle against the 13 collision spheres, damping) from randomly
    initialised but realistic arrays: the timing of a policy depends on the tree's size, not on its fitted
    values.
    """
    from rmpcli.policy import build_policy
    from rmpcli.robots.panda import PandaModel
    from rmpcli.tree_spec import validate_tree_spec

    model = PandaModel.from_config({})
    obstacles = {"pole": POLE} if obstacles is None else obstacles
    names = ["gripper", "finger_left", "finger_right"]
    leaves: dict = {n: {"type": "learned", "subtask": n, "damping": 10.0} for n in names}
    leaves["joint_limits"] = {"type": "joint_limit", "active_distance": 0.2, "weight": 1.0, "gain": 1.0,
                              "damping": 10.0}
    for oname in obstacles:
        leaves[f"avoid_{oname}"] = {"type": "collision", "obstacle": oname, "active_distance": 0.1}
    leaves.update(extra_leaves or {})
    leaves["damping"] = {"type": "damping", "gain": 1.0, "weight": 0.01}
    spec = validate_tree_spec({"name": "synthetic", "leaves": leaves, "obstacles": obstacles},
                              control_points=model.point_names[: model.n_control_points], n_spheres=model.n_spheres,
                              subtasks=names)
    # object pose: rotation 30° about z; the gripper's subtask point at the ready pose = its start
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x = model.forward(np.asarray([READY_Q]))[0][0]  # (P, 3) m
    start = np.array([0.12, -0.08, 0.10])
    shift = np.array([0.0, 0.0, 0.05])
    t = x[0] - R @ (start + shift)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, t
    learned = {}
    for i, n in enumerate(names):
        start_i = R.T @ (x[i] - t) - shift  # each control point starts at its own curve's start
        metric = None if n in identity_metric else SyntheticMetric(hidden=hidden)
        learned[n] = synthetic_learned_parts(start_i, n_centers=n_centers, metric=metric, seed=seed + i,
                                             goal_shift=shift)
        if warp:
            learned[n].warp = synthetic_warp(learned[n].centers, seed=seed + i)
    return build_policy(spec, model, learned, pose)
