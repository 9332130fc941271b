"""A synthetic stand-in for a user's own Franka task: ~1 m reaching motions logged the way real
joint loggers log them (~250 Hz with jittery stamps, long static stretches, sensor noise).

This is *generated* data, not a recording: the issue's held-out task (10 kinesthetic demos of ~1 m
reaches, two groups, with and without an obstacle in the way, ~250 Hz) is held by whoever filed it.
The generator reproduces the properties that broke the drawer's settings on it, so that the derived
settings of ``task=franka_reach`` can be checked on something other than the two shipped tasks:

- motion: the gripper centre (``panda_grasptarget``, 0.1034 m below the hand's flange) moves ~1 m
  from a start region at the robot's left to a goal at its right front, hand pointing down; group
  ``direct`` bows sideways a little, group ``over`` passes over an obstacle (a via point 0.25 m
  higher half way). Minimum-jerk timing with a random skew, 2.5-4.5 s of motion.
- joints from pybullet's IK (``calculateInverseKinematics``, warm-started at the previous sample, so
  the joint path is continuous), inside the datasheet limits;
- 2-5 s static at the start and 1.5-4 s at the end, a slow creep (≤ 5 mrad) before the motion, a
  hand tremor (low-pass noise, 0.3 mrad) and encoder noise (20 µrad);
- stamps at 250 Hz with 0.8 ms Gaussian jitter (sorted: two stamps now and then lie well under 1 ms
  apart) and ~1 % dropped samples; the joints are sampled at the stamped times.

Usage::

    python benchmarks/reach_standin.py OUT_FOLDER [--n 10] [--seed 0] [--rate 250] [--tremor 3e-4] [--noise 2e-5]
                                       [--scale 1.0] [--turn 0]

writes ``OUT_FOLDER/demo_00.csv ...`` (columns ``t,q1..q7,finger1,finger2``; no ``record_on``).

``--turn DEG``: the first half of the demos turn the hand DEG/2 one way about its approach axis while they
move, the second half (``demo_05`` ... of 10) DEG/2 the other way, so the set ends in two grasps DEG apart
(a lab's demos that end in two good grasps of one object; 180: the same grasp with the fingers swapped).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

GOAL = np.array([0.60, -0.40, 0.20])  # m, base frame: the gripper centre's goal
START = np.array([0.25, 0.45, 0.50])  # m, base frame: centre of the start region
LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])  # rad, datasheet
UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
REST = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])  # rad: IK's null-space rest pose
TIP = 11  # pybullet link index of panda_grasptarget


def min_jerk(tau: np.ndarray) -> np.ndarray:
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def lowpass_noise(rng: np.random.Generator, n: int, dim: int, std: float, alpha: float) -> np.ndarray:
    """First-order low-pass filtered white noise, (n, dim), scaled to ``std``."""
    w = rng.normal(size=(n, dim))
    y = np.zeros_like(w)
    for k in range(1, n):
        y[k] = alpha * y[k - 1] + (1 - alpha) * w[k]
    s = y.std(axis=0, keepdims=True)
    return std * y / np.where(s > 0, s, 1.0)


def one_demo(p, robot: int, rng: np.random.Generator, group: str, rate: float, tremor_std: float = 3e-4,
             noise_std: float = 2e-5, scale: float = 1.0, turn: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (T,) s and joints (T, 7) rad of one demonstration; ``scale`` shrinks the reach about the
    goal (start region, bow and via point; durations unchanged); ``turn`` (rad) turns the hand about its
    approach axis by that much more over the motion, so the demo ends in another grasp of the same goal."""
    start = START + rng.uniform(-0.06, 0.06, 3)
    if scale != 1.0:  # (scale 1 leaves the sets of earlier measurements bit for bit as they were)
        start = GOAL + scale * (start - GOAL)
    goal = GOAL + rng.uniform(-0.004, 0.004, 3)
    mid = 0.5 * (start + goal)
    side = np.cross(goal - start, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    if group == "over":
        via = mid + scale * (np.array([0.0, 0.0, 0.25 + rng.uniform(-0.03, 0.03)]) + side * rng.uniform(-0.03, 0.03))
    else:
        via = mid + scale * (side * rng.uniform(-0.08, 0.08) + np.array([0.0, 0.0, rng.uniform(-0.03, 0.03)]))
    t_move = rng.uniform(2.5, 4.5)
    t_pre, t_post = rng.uniform(2.0, 5.0), rng.uniform(1.5, 4.0)
    total = t_pre + t_move + t_post
    # stamps: nominal grid, jittered, ~1 % dropped, strictly increasing
    grid = np.arange(0.0, total, 1.0 / rate)
    keep = rng.random(grid.size) > 0.01
    keep[0] = keep[-1] = True
    t = grid[keep] + rng.normal(0.0, 0.0008, int(keep.sum()))
    t[0] = 0.0
    t = np.sort(t)  # a logger writes messages in the order they arrive
    t = t + np.arange(t.size) * 1e-9  # strictly increasing even where two stamps tie
    tau = np.clip((t - t_pre) / t_move, 0.0, 1.0)
    skew = rng.uniform(0.8, 1.25)
    s = min_jerk(tau**skew)
    # quadratic Bezier through ``via`` at s = 0.5
    ctrl = 2 * via - 0.5 * (start + goal)
    path = ((1 - s) ** 2)[:, None] * start + (2 * s * (1 - s))[:, None] * ctrl + (s**2)[:, None] * goal
    yaw0, yaw1 = rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3) + turn
    q = np.empty((t.size, 7))
    cur = REST.copy()
    for j in range(7):
        p.resetJointState(robot, j, cur[j])
    for k in range(t.size):
        orn = p.getQuaternionFromEuler([math.pi, 0.0, yaw0 + (yaw1 - yaw0) * s[k]])
        sol = p.calculateInverseKinematics(robot, TIP, path[k].tolist(), orn, lowerLimits=LOWER.tolist(),
                                           upperLimits=UPPER.tolist(), jointRanges=(UPPER - LOWER).tolist(),
                                           restPoses=REST.tolist(), maxNumIterations=200, residualThreshold=1e-6)
        cur = np.clip(np.asarray(sol[:7]), LOWER + 1e-3, UPPER - 1e-3)
        for j in range(7):
            p.resetJointState(robot, j, cur[j])
        q[k] = cur
    moving = (t > t_pre) & (t < t_pre + t_move)
    # a slow creep before the motion (grows to <= 5 mrad), faded out while moving
    creep = np.where(t <= t_pre, (t / t_pre) ** 2, 1.0 - s)[:, None] * rng.uniform(-0.005, 0.005, 7)
    tremor = lowpass_noise(rng, t.size, 7, tremor_std, 0.97) * np.where(moving, 1.0, 0.3)[:, None]
    q = q + creep + tremor + rng.normal(0.0, noise_std, q.shape)
    return t, np.clip(q, LOWER, UPPER)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=250.0)
    ap.add_argument("--tremor", type=float, default=3e-4, help="rad, std of the hand tremor (0.3x of it when static)")
    ap.add_argument("--noise", type=float, default=2e-5, help="rad, std of the white encoder noise")
    ap.add_argument("--scale", type=float, default=1.0, help="shrink the reach about the goal (0.4: ~0.4 m reaches)")
    ap.add_argument("--turn", type=float, default=0.0, help="deg: the two halves of the demos end this far "
                    "apart about the approach axis (two grasps)")
    a = ap.parse_args()
    if not 0 < a.scale <= 1:
        ap.error(f"--scale {a.scale}: give a number in (0, 1] (longer reaches leave the Panda's workspace)")
    import pybullet as p
    import pybullet_data

    cid = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath())
    robot = p.loadURDF("franka_panda/panda.urdf", useFixedBase=True)
    rng = np.random.default_rng(a.seed)
    a.out.mkdir(parents=True, exist_ok=True)
    for i in range(a.n):
        group = "direct" if i % 2 == 0 else "over"
        # the two halves turn half the angle each way: 180° from one grasp alone would take joint 7 past its limit
        turn = math.radians(a.turn) / 2 * (1.0 if i >= a.n - a.n // 2 else -1.0) if a.turn else 0.0
        t, q = one_demo(p, robot, rng, group, a.rate, a.tremor, a.noise, a.scale, turn)
        fingers = np.full((t.size, 2), 0.04)
        table = np.column_stack([t, q, fingers])
        header = "t,q1,q2,q3,q4,q5,q6,q7,finger1,finger2"
        np.savetxt(a.out / f"demo_{i:02d}.csv", table, delimiter=",", header=header, comments="", fmt="%.9f")
        print(f"{a.out / f'demo_{i:02d}.csv'}: {group}, turned {math.degrees(turn):+.0f} deg, {t.size} samples, "
              f"{t[-1]:.1f} s, q7 ends at {q[-1, 6]:.2f} rad")
    p.disconnect(cid)


if __name__ == "__main__":
    main()
