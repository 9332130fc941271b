"""Grasp groups of a robot task's demonstrations, and goals one rigid hand can reach (:func:`group_grasps`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.transform import Rotation

from rmpcli.errors import ConfigError, DemoError

#: How a robot task's goals are set (recorded in demos.h5 and policy.h5; docs/method.md).
GOAL_RULE = ("points on one link: the rigid placement of the link's points nearest (least squares) to the chosen "
             "grasp group's mean end points; a point alone on its link: that group's mean end point")


@dataclass
class Grasps:
    """The outcome of :func:`group_grasps` for K demos and the control points ``names``.

    Points on one link (the gripper centre and the fingertips on ``panda_hand``) end where the hand's pose
    puts them. Demos that end in different hand poses (two good grasps of one object, 80-90° apart about the
    approach axis) would give each point the mean of its end points: a set of goals no hand pose reaches.

    The method (pure numpy, positions in m in the object frame):

    - the *end shape* of demo k is its hand points' end positions minus their centroid, (H, 3): what the
      hand's rotation sets, with the translation removed;
    - a turn-symmetric hand (a parallel gripper, ``robot.hand.turn_symmetric``) turned 180° about its
      approach axis is the same grasp with the finger labels swapped: such a demo has its labels swapped
      for the whole demo (:attr:`Grasps.swapped`), the minority side's (ties: the side whose joints travel more);
    - demos whose end shapes lie within ``tolerance`` (largest point distance, m) of each other, chained
      (single linkage), form one group; groups are numbered largest first (ties: the group holding
      ``prefer``, the demo of least mean DTW);
    - the chosen group's hand points get their goals from one pose: the rigid placement of the link's
      offsets nearest, in least squares, to the group's mean end points (Kabsch), which is also the pose
      nearest to every group demo's end points;
    - each point learns from the chosen group's demos and from any other demo whose end point lies within
      ``tolerance`` of the point's goal (the gripper centre, on the turn axis, keeps them all).
    """

    group: np.ndarray  # (K,) int, each demo's grasp group, 0 = the largest
    swapped: np.ndarray  # (K,) bool, the demo's symmetric points' labels were swapped (a 180° turn)
    chosen: int  # the group whose hand pose sets the goals
    goals: dict[str, np.ndarray]  # control point -> (3,) m, object frame: its goal
    used: dict[str, np.ndarray]  # control point -> (K,) bool: the demos the point's leaf learns from
    angles: list[tuple[float, float]] = field(default_factory=list)  # per group: (deg total, deg about the
    #                                                                  approach axis) from the chosen group
    summary: list[str] = field(default_factory=list)  # what the run log and summary say (:func:`summary`)


@dataclass(frozen=True)
class ControlPoints:
    """A task's C control points, as :func:`group_grasps` places them on the robot's links."""

    names: list[str]  # (C,)
    links: list[str]  # (C,) each point's URDF link
    offsets: np.ndarray  # (C, 3) m, each point in its link's frame


@dataclass(frozen=True)
class Hand:
    """The robot's hand (``robot.hand``)."""

    link: str | None  # the link the hand's points are on; None: no hand
    approach_axis: np.ndarray  # (3,) the axis the hand approaches along, link frame (any length > 0)
    turn_symmetric: bool  # a 180° turn about the approach axis is the same grasp (a parallel gripper)


def symmetric_permutation(offsets: np.ndarray, axis: np.ndarray, atol: float = 1e-3) -> np.ndarray | None:
    """The permutation (H,) that a 180° turn about ``axis`` (link frame, through the link origin) makes of
    the points at ``offsets`` (H, 3) m, or None where a turned point lands on none of them (within atol m)."""
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    turned = 2.0 * np.outer(offsets @ a, a) - offsets  # R(π about a) o = 2 (o·a) a - o
    dist = np.linalg.norm(turned[:, None, :] - offsets[None, :, :], axis=2)
    perm = dist.argmin(axis=1)
    if not np.all(dist[np.arange(len(offsets)), perm] <= atol) or len(set(perm.tolist())) != len(perm):
        return None
    return perm


def shape_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between corresponding points of two centred end shapes (H, 3), m."""
    return float(np.linalg.norm(a - b, axis=1).max())


def rigid_fit(offsets: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), p (3,)) minimising Σ ‖R o_i + p − t_i‖² over rotations (Kabsch, no reflection); offsets
    and targets (H, 3). Two points fix the pose up to a turn about their line, which moves neither."""
    oc, tc = offsets.mean(axis=0), targets.mean(axis=0)
    u, _, vt = np.linalg.svd((targets - tc).T @ (offsets - oc))
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    R = u @ np.diag([1.0, 1.0, d]) @ vt
    return R, tc - R @ oc


def _angles(R_ref: np.ndarray, R_other: np.ndarray, axis_link: np.ndarray) -> tuple[float, float]:
    """Rotation from the reference hand pose to another, (total deg, deg about the approach axis)."""
    rel = Rotation.from_matrix(R_ref.T @ R_other)  # in the hand's frame
    qx, qy, qz, qw = rel.as_quat()
    a = axis_link / np.linalg.norm(axis_link)
    twist = 2.0 * np.degrees(np.arctan2(np.dot([qx, qy, qz], a), qw))
    twist = (twist + 180.0) % 360.0 - 180.0
    return float(np.degrees(rel.magnitude())), float(abs(twist))


def _clusters(dmat: np.ndarray, tolerance: float) -> np.ndarray:
    """(K,) cluster labels from 0: single linkage of the (K, K) distances, cut at ``tolerance``."""
    if len(dmat) < 2:
        return np.zeros(len(dmat), dtype=int)
    return fcluster(linkage(dmat[np.triu_indices(len(dmat), 1)], method="single"), t=tolerance,
                    criterion="distance") - 1


def _labels_within(labels: np.ndarray, dmat: np.ndarray, flipped: np.ndarray, tolerance: float,
                   travel: np.ndarray) -> np.ndarray:
    """(K,) bool: the demos whose symmetric labels to swap so that each group agrees. Walks each group from
    its best-connected demo along links within ``tolerance`` (a child takes its parent's labels, swapped
    where the flipped shape is the nearer); then the side most of the group is on keeps its labels (ties:
    the side whose demos' joints travel less, ``travel`` (K,) rad: its hand pose is the nearer to reach)."""
    K = len(labels)
    swap = np.zeros(K, dtype=bool)
    near = np.minimum(dmat, flipped) <= tolerance
    for g in np.unique(labels):
        members = [int(k) for k in np.flatnonzero(labels == g)]
        root = max(members, key=lambda k: (int(near[k, members].sum()), -k))
        seen, todo = {root}, [root]
        while todo:
            p = todo.pop(0)
            for j in members:
                if j not in seen and near[p, j]:
                    swap[j] = swap[p] ^ bool(flipped[p, j] < dmat[p, j])
                    seen.add(j)
                    todo.append(j)
        n_swapped = int(swap[members].sum())
        on = np.array(members)
        tie_flip = 2 * n_swapped == len(members) and travel[on[swap[on]]].mean() < travel[on[~swap[on]]].mean()
        if 2 * n_swapped > len(members) or tie_flip:
            swap[members] = ~swap[members]
    return swap


def group_grasps(points: ControlPoints, ends: np.ndarray, hand: Hand, *, tolerance: float, choice: str | int,
                 prefer: Callable[[], int], travel: np.ndarray | None = None) -> Grasps:
    """Group K demos by their end hand pose and give every control point its goal (method: :class:`Grasps`).

    ``points``: the C control points; ``ends`` (K, C, 3) m, object frame: each demo's end point of each control
    point, any label swap *not* applied (this function decides it); ``hand``: the robot's hand; ``tolerance``
    m; ``choice`` ``auto`` or a group number (``task.grasp``); ``prefer`` gives the demo whose group wins a tie
    of sizes (called only on a tie); ``travel`` (K,) rad each demo's joint travel (‖q_end − q_start‖), which
    breaks a tie between the two sides of a symmetric grasp.
    """
    names, links, offsets = points.names, points.links, points.offsets
    hand_link, approach_axis = hand.link, hand.approach_axis
    K, C = ends.shape[0], ends.shape[1]
    ends = np.array(ends, dtype=np.float64)
    bodies = {ln: [c for c in range(C) if links[c] == ln] for ln in dict.fromkeys(links)}
    rigid = {ln: idx for ln, idx in bodies.items() if len(idx) >= 2}
    swapped = np.zeros(K, dtype=bool)
    perm = None
    if hand.turn_symmetric and hand_link in rigid:
        h = rigid[hand_link]
        p = symmetric_permutation(offsets[h], approach_axis)
        if p is not None and not np.array_equal(p, np.arange(len(h))):
            perm = (h, [h[i] for i in p])
    shapes = {ln: ends[:, idx] - ends[:, idx].mean(axis=1, keepdims=True) for ln, idx in rigid.items()}

    def dist(k: int, j: int, flip_j: bool = False) -> float:
        out = 0.0
        for ln, idx in rigid.items():
            b = shapes[ln][j]
            if flip_j and perm is not None and ln == hand_link:
                b = b[[idx.index(c) for c in perm[1]]]
            out = max(out, shape_distance(shapes[ln][k], b))
        return out

    dmat = np.array([[dist(k, j) for j in range(K)] for k in range(K)])
    if perm is not None:  # group up to the symmetry, then make the labels agree inside each group
        flipped = np.array([[dist(k, j, True) for j in range(K)] for k in range(K)])
        labels = _clusters(np.minimum(dmat, flipped), tolerance) if rigid and K > 1 else np.zeros(K, dtype=int)
        swapped = _labels_within(labels, dmat, flipped, tolerance, np.zeros(K) if travel is None else travel)
        for j in np.flatnonzero(swapped):
            ends[j, perm[0]] = ends[j, perm[1]].copy()
        shapes = {ln: ends[:, idx] - ends[:, idx].mean(axis=1, keepdims=True) for ln, idx in rigid.items()}
    else:
        labels = _clusters(dmat, tolerance) if rigid and K > 1 else np.zeros(K, dtype=int)
    sizes = np.bincount(labels)
    tie = len(sizes) > 1 and int(np.sort(sizes)[-1]) == int(np.sort(sizes)[-2])
    first = int(labels[prefer()]) if tie else -1
    order = sorted(range(len(sizes)), key=lambda g: (-sizes[g], g != first, g))
    group = np.array([order.index(g) for g in labels], dtype=int)
    n_groups = len(order)
    if choice == "auto":
        chosen = 0
    else:
        chosen = int(choice)
        if not 0 <= chosen < n_groups:
            raise ConfigError(f"task.grasp={choice}: the demos end in {n_groups} grasp group(s); use auto or "
                              f"0..{n_groups - 1}")
    members = group == chosen
    goals: dict[str, np.ndarray] = {}
    for ln, idx in bodies.items():
        mean_end = ends[members][:, idx].mean(axis=0)
        if ln in rigid:
            R, p = rigid_fit(offsets[idx], mean_end)
            placed = offsets[idx] @ R.T + p
            for i, c in enumerate(idx):
                goals[names[c]] = placed[i]
        else:
            goals[names[idx[0]]] = mean_end[0]
    angles: list[tuple[float, float]] = []
    if hand_link in rigid:
        idx = rigid[hand_link]
        R_ref, _ = rigid_fit(offsets[idx], ends[members][:, idx].mean(axis=0))
        for g in range(n_groups):
            R_g, _ = rigid_fit(offsets[idx], ends[group == g][:, idx].mean(axis=0))
            angles.append(_angles(R_ref, R_g, np.asarray(approach_axis, dtype=np.float64)))
    used = {n: members | (np.linalg.norm(ends[:, c] - goals[n], axis=1) <= tolerance) for c, n in enumerate(names)}
    return Grasps(group, swapped, chosen, goals, used, angles)


def check_reconcilable(g: Grasps, demo_names: list[str], choice: str | int, tolerance: float) -> None:
    """Refuse (DemoError, one line) demos whose ends cannot be reconciled: with ``task.grasp=auto``, no group
    holds half of them."""
    K = len(g.group)
    size = int((g.group == 0).sum())
    if choice == "auto" and 2 * size < K:
        parts = "; ".join(f"group {k}: {_span(np.flatnonzero(g.group == k), demo_names)}"
                          + (f" ({g.angles[k][0]:.0f}° from group 0)" if g.angles and k else "")
                          for k in range(int(g.group.max()) + 1))
        raise DemoError(f"the demos end in {int(g.group.max()) + 1} hand poses and none holds half of them "
                        f"(end shapes more than preprocess.grasp_tolerance={tolerance:g} m apart): {parts}; pick "
                        "one with task.grasp=K, drop demos, or split the task")


def _span(idx: np.ndarray, names: list[str]) -> str:
    """'demos 6-10 (demo_05 ... demo_09)' style text of demo indices (1-based numbers)."""
    nums = [int(i) + 1 for i in idx]
    if not nums:
        return "no demos"
    runs, start = [], nums[0]
    for a, b in zip(nums, nums[1:] + [-1], strict=True):
        if b != a + 1:
            runs.append(f"{start}" if start == a else f"{start}–{a}")
            start = b
    label = "demo" if len(nums) == 1 else "demos"
    return f"{label} {', '.join(runs)} ({', '.join(names[i] for i in idx[:3])}{' …' if len(idx) > 3 else ''})"


def summary(g: Grasps, names: list[str], demo_names: list[str], pair: tuple[str, str] | None) -> list[str]:
    """The lines the run log says about the grasps (none when every demo ends in one grasp, unswapped)."""
    lines = []
    if g.swapped.any():
        what = f"{pair[0]} and {pair[1]} swapped" if pair else "its symmetric points swapped"
        lines.append(f"{_span(np.flatnonzero(g.swapped), demo_names)} end turned 180° about the approach axis: "
                     f"the same grasp with {what}; their labels are swapped for the whole demo")
    n_groups = int(g.group.max()) + 1
    members = np.flatnonzero(g.group == g.chosen)
    for k in range(n_groups):
        if k == g.chosen:
            continue
        idx = np.flatnonzero(g.group == k)
        takers = [n for n in names if g.used[n][idx].all()]
        total, twist = g.angles[k] if g.angles else (float("nan"), float("nan"))
        lines.append(f"{_span(idx, demo_names)} end {total:.0f}° away ({twist:.0f}° about the approach axis): "
                     f"used by {', '.join(takers) if takers else 'no leaf'} only")
    if n_groups > 1:
        lines.append(f"goals from {_span(members, demo_names)} (task.grasp={g.chosen} of {n_groups} grasp groups; "
                     "task.grasp=K picks another)")
    return lines
