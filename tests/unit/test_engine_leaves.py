"""Every registered leaf type, every parameter, through the real builder and the one engine.

The tests iterate over :data:`rmpcli.engine.registry.LEAF_TYPES` (nothing is listed by hand):

- **energy identity** (independent of the kernels' force terms): each leaf is a GDS, so with its
  dissipation parameters at 0 the tree's energy Σ(½ẏᵀGẏ + Φ) is conserved along q̈ = M_r^† f_r.
  dE/dt is measured by central differences of the energy alone, at states where every barrier,
  goal and learned leaf is active; with the dissipation parameters sampled, dE/dt ≤ 0;
- **every parameter matters**: changing any one parameter of any leaf type changes the root RMP at
  some sampled state (a parameter the engine ignored would fail here).
"""

from __future__ import annotations

import numpy as np
import pytest

from rmpcli.bench.synthetic import READY_Q, synthetic_learned_parts
from rmpcli.engine.registry import LEAF_TYPES, leaf_params
from rmpcli.policy import build_policy, validate_tree_spec
from rmpcli.robots.panda import PandaModel

KINDS = sorted(LEAF_TYPES)
OBSTACLE = {"shape": "sphere", "center": [0.45, 0.05, 0.45], "radius": 0.08}


@pytest.fixture(scope="module")
def model():
    return PandaModel.from_config({})


def _spec_leaf(kind: str, params: dict) -> dict:
    leaf = {"type": kind, **params}
    if kind == "learned":
        leaf["subtask"] = "gripper"
    elif kind == "goal_attractor":
        leaf.update(point="gripper", goal=[0.4, 0.1, 0.3], frame="base")
    elif kind == "collision":
        leaf["obstacle"] = "ball"
    elif kind == "posture":
        leaf["target"] = [v + 0.2 for v in READY_Q]
    return leaf


def _policy(model, kind: str, params: dict, *, damping_gain: float = 0.0):
    """A tree with one leaf of ``kind`` and a damping leaf (weight 0.05, so M_r is definite)."""
    leaves = {"leaf": _spec_leaf(kind, params)}
    if kind != "damping":
        leaves["floor"] = {"type": "damping", "gain": damping_gain, "weight": 0.05}
    spec = validate_tree_spec({"leaves": leaves, "obstacles": {"ball": OBSTACLE}},
                              control_points=model.point_names[: model.n_control_points], n_spheres=model.n_spheres,
                              subtasks=["gripper"])
    x0 = model.forward(np.asarray([READY_Q]))[0][0, 0]
    learned = {"leaf": synthetic_learned_parts(np.array([0.1, -0.05, 0.08]), n_centers=60, seed=3)} \
        if kind == "learned" else {}
    pose = np.eye(4)
    pose[:3, 3] = x0 - np.array([0.1, -0.05, 0.08])  # the synthetic curve starts at the ready pose's gripper
    return build_policy(spec, model, learned, pose)


def _sample(kind: str, rng, zero_dissipation: bool) -> dict:
    lt = LEAF_TYPES[kind]
    for _ in range(100):
        p = {k: float(rng.uniform(*v.span)) for k, v in lt.params.items()}
        if zero_dissipation:
            p.update({k: 0.0 for k in lt.dissipation})
        try:
            leaf_params(kind, p)
            return p
        except ValueError:
            continue
    raise AssertionError(f"no valid sample of {kind} parameters from their spans")


def _states(model, rng, n: int = 40):
    """Near the ready pose (the learned curve, the goal and the ball are around the hand), some rows
    at and beyond the joint limits, some faster than the velocity limits."""
    q = np.asarray(READY_Q) + rng.normal(0, 0.25, (n, 7))
    lo, hi = model.lower, model.upper
    near = rng.uniform(-0.01, 0.25, (n // 4, 7))
    q[: n // 4] = np.where(rng.uniform(size=(n // 4, 7)) < 0.5, lo + near, hi - near)
    q = np.clip(q, lo - 0.01, hi + 0.01)
    qd = rng.normal(0, 0.6, (n, 7))
    qd[-n // 4:] *= 4.0  # beyond the velocity caps' max_ratio
    return q, qd


@pytest.mark.parametrize("kind", KINDS)
def test_every_leaf_conserves_energy_without_dissipation_and_dissipates_with_it(model, kind):
    rng = np.random.default_rng(KINDS.index(kind))
    for trial in range(3):
        for zero in (True, False):
            pol = _policy(model, kind, _sample(kind, rng, zero), damping_gain=0.0 if zero else 1.0)
            q, qd = _states(model, rng)
            a = pol(q, qd)
            hs = 1e-6
            rates = []
            for h in (hs, hs / 2):
                rates.append((pol.energy(q + h * qd, qd + h * a) - pol.energy(q - h * qd, qd - h * a)) / (2 * h))
            # the size of the energy exchange that must cancel: the potential and kinetic parts' own rates
            ex = np.abs(pol.energy(q + hs * qd, qd) - pol.energy(q - hs * qd, qd)) / (2 * hs) \
                + np.abs(pol.energy(q, qd + hs * a) - pol.energy(q, qd - hs * a)) / (2 * hs)
            smooth = np.abs(rates[0] - rates[1]) <= 1e-6 * (ex + 1e-9)  # no kink inside the difference
            assert smooth.mean() > 0.8, (kind, smooth.mean())
            r = rates[1][smooth]
            if zero:
                assert np.all(np.abs(r) <= 1e-5 * (ex[smooth] + 1e-9)), (kind, trial, np.abs(r).max())
            else:
                assert np.all(r <= 1e-5 * (ex[smooth] + 1e-9)), (kind, trial)
            # the states exercise the leaf: energy is exchanged or dissipated (a leaf without a potential
            # and without dissipation leaves the robot at rest: q̈ = 0)
            assert np.abs(ex).max() > 0 or (r.min() < 0 if not zero else np.abs(a).max() == 0), kind


@pytest.mark.parametrize("kind", KINDS)
def test_every_parameter_changes_the_root_rmp(model, kind):
    rng = np.random.default_rng(100 + KINDS.index(kind))
    base = _sample(kind, rng, False)
    q, qd = _states(model, np.random.default_rng(7), n=200)
    f0, M0 = _policy(model, kind, base).root_rmp(q, qd)
    for name in LEAF_TYPES[kind].params:
        changed = dict(base)
        for factor in (1.3, 0.7):
            changed[name] = base[name] * factor
            try:
                leaf_params(kind, changed)
                break
            except ValueError:
                continue
        else:
            pytest.fail(f"{kind}.{name}: no valid perturbation")
        f1, M1 = _policy(model, kind, changed).root_rmp(q, qd)
        diff = max(float(np.abs(f1 - f0).max() / (np.abs(f0).max() + 1e-12)),
                   float(np.abs(M1 - M0).max() / (np.abs(M0).max() + 1e-12)))
        assert diff > 1e-9, f"{kind}.{name} changes nothing: the engine ignores it"
