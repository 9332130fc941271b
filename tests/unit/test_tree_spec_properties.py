"""Property tests: whatever a tree spec holds, parsing and compiling it gives a policy or a
ConfigError — nothing else (KeyError, TypeError, ValueError, torch errors, ...) escapes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rmpcli.engine.registry import LEAF_TYPES, OBSTACLE_SHAPES, leaf_fields
from rmpcli.errors import ConfigError
from rmpcli.policy import build_policy, validate_tree_spec
from rmpcli.robots.panda import PandaModel

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                             HealthCheck.function_scoped_fixture])
CPS = ["gripper", "finger_left", "finger_right"]

scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=6), st.sampled_from(CPS + ["wall", "base", "object", "spheres", "learned"]))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=5), inner, max_size=3)),
                      max_leaves=8)
vec3 = st.lists(st.floats(-2, 2), min_size=3, max_size=3)


def _valid(draw, key, default):
    """A value the field would accept (most of the time), by its default's type."""
    if key in ("point", "subtask"):
        return draw(st.sampled_from(CPS))
    if key == "obstacle":
        return draw(st.sampled_from(["wall", "ball"]))
    if key == "frame":
        return draw(st.sampled_from(["base", "object"]))
    if key == "goal":
        return draw(vec3)
    if key == "points":
        return "spheres"
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        return draw(st.floats(1e-3, 5.0))
    return default


@st.composite
def leaves(draw):
    kind = draw(st.sampled_from(sorted(LEAF_TYPES) + ["magic"]))
    if kind == "learned":  # no learned artifacts in these tests: the parser must refuse it cleanly
        return {"type": kind, "subtask": draw(st.sampled_from(CPS))}
    fields = leaf_fields(kind) if kind in LEAF_TYPES else {"x": 1}
    out = {"type": kind}
    if kind == "goal_attractor":
        out.update(point=draw(st.sampled_from(CPS)), goal=draw(vec3))
    if kind == "collision":
        out["obstacle"] = draw(st.sampled_from(["wall", "ball"]))
    for k in draw(st.lists(st.sampled_from(sorted(fields) + ["bogus"]), max_size=4, unique=True)):
        hostile = draw(st.integers(0, 4)) == 0
        out[k] = draw(values) if hostile or k == "bogus" else _valid(draw, k, fields[k])
    return out


@st.composite
def obstacles(draw):
    shape = draw(st.sampled_from(sorted(OBSTACLE_SHAPES) + ["cone"]))
    out = {"shape": shape}
    req, opt = OBSTACLE_SHAPES.get(shape, (("radius",), ()))
    for k in (*req, *opt):
        if k == "R" and draw(st.booleans()):
            continue
        if draw(st.integers(0, 5)) == 0:
            out[k] = draw(values)
        elif k in ("radius", "half_length"):
            out[k] = draw(st.floats(0.01, 0.5))
        elif k == "R":
            out[k] = np.eye(3).tolist()
        else:
            out[k] = draw(vec3)
    return out


specs = st.one_of(
    values,
    st.fixed_dictionaries({"leaves": st.dictionaries(st.text(min_size=1, max_size=6), leaves(), min_size=1,
                                                     max_size=4)},
                          optional={"obstacles": st.dictionaries(st.sampled_from(["wall", "ball"]), obstacles(),
                                                                 max_size=2),
                                    "name": scalars}),
)


@pytest.fixture(scope="module")
def model():
    return PandaModel.from_config({})


@SETTINGS
@given(spec=specs)
# found by this test on CI: a list or mapping where a name belongs raised TypeError (unhashable)
@example(spec={"leaves": {"0": {"type": "collision", "obstacle": []}}})
@example(spec={"leaves": {"0": {"type": ["damping"]}}})
@example(spec={"leaves": {"0": {"type": "damping"}}, "obstacles": {"o": {"shape": {}}}})
# found by this test after the engine rewrite: a mapping where a box's R belongs raised TypeError
@example(spec={"leaves": {"0": {"type": "collision", "obstacle": "wall"}},
               "obstacles": {"wall": {"shape": "box", "center": None, "half_extents": None, "R": {}}}})
def test_any_spec_compiles_or_raises_config_error(spec, model):
    try:
        valid = validate_tree_spec(spec, control_points=CPS, n_spheres=model.n_spheres, subtasks=[])
        policy = build_policy(valid, model, {}, np.eye(4))
    except ConfigError:
        return
    q = np.zeros((1, 7))
    q[0, 3], q[0, 5] = -1.5, 1.5
    qdd = policy(q, np.zeros((1, 7)))
    assert qdd.shape == (1, 7) and np.isfinite(qdd).all()
