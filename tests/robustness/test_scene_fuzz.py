"""Fuzz the scene parser: random TOML trees from the schema's keys, with values of every type, raise
nothing but SceneError (issue 13, "Beyond fixing")."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robust_helpers import tiny
from taichi_dem.errors import SceneError
from taichi_dem.scene.parse import apply_overrides, scene_from_dict

SCHEMA = {
    "simulation": ("dt", "end_time", "integrator", "precision", "effects", "gravity", "allow_unstable",
                   "allow_long", "skin", "neighbour_capacity", "execution", "stop_when_decided"),
    "guards": ("max_overlap_ratio", "warn_overlap_ratio", "max_step_displacement", "energy_rise", "check_every"),
    "bed": ("kind", "material", "nx", "ny", "nz", "diameter", "porosity", "n", "footprint", "mean", "std",
            "distribution", "seed", "periodic", "path", "settle", "settle_quiet_speed", "settle_max_time",
            "settle_damping", "floor", "side_walls"),
    "impact": ("speed", "diameter", "material", "offset", "height", "angle"),
    "output": ("dir", "track_every", "frames_every", "checkpoint_every"),
}
ITEMS = {
    "particles": ("name", "position", "velocity", "diameter", "material", "fixed"),
    "walls": ("point", "normal", "material"),
}
MATERIAL = ("density", "youngs_modulus", "poisson_ratio", "yield_stress", "surface_energy", "friction")
NAMES = ("bronze", "glass", "copper", "dust", "auto", "hertz", "friction", "cubic_lattice", "random", "file",
         "f32", "velocity_verlet", "lognormal")

scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-2**63, max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 1e-300, 1e300, 5.5e-5, 0.3, 0.49999, -0.99, 1e-9, 2**31, 10**13]),
    st.text(max_size=8),
    st.sampled_from(NAMES),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.sampled_from(NAMES), inner, max_size=3)),
                      max_leaves=8)
vectors = st.lists(st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=32), scalars), min_size=0,
                   max_size=4)


def table(keys):
    return st.dictionaries(st.sampled_from(keys + ("unknown",)), st.one_of(values, vectors), max_size=len(keys))


materials = st.dictionaries(st.sampled_from(NAMES), st.one_of(table(MATERIAL), values), max_size=3)
scenes = st.fixed_dictionaries({}, optional={
    **{name: st.one_of(table(keys), values) for name, keys in SCHEMA.items()},
    **{name: st.one_of(st.lists(st.one_of(table(keys), values), max_size=3), values) for name, keys in ITEMS.items()},
    "materials": st.one_of(materials, values),
    "physics": values,
})


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes)
def test_random_scene_trees_raise_only_scene_errors(raw):
    try:
        scene_from_dict(raw)
    except SceneError as exc:
        message = str(exc)
        assert message and "\n" not in message


keys = st.lists(st.sampled_from(tuple(SCHEMA) + tuple(ITEMS) + ("materials", "0", "1", "x") +
                                SCHEMA["simulation"] + ITEMS["particles"]), min_size=1, max_size=4)


@settings(max_examples=100, deadline=None)
@given(scenes, st.lists(st.tuples(keys, values), max_size=3))
def test_random_overrides_raise_only_scene_errors(raw, overrides):
    try:
        scene_from_dict(apply_overrides(raw, overrides))
    except SceneError as exc:
        assert "\n" not in str(exc)


paths = st.one_of(
    st.tuples(st.sampled_from(tuple(SCHEMA)), st.sampled_from(sum(SCHEMA.values(), ())),
              st.lists(st.sampled_from(("x", "0", "1")), max_size=2)).map(lambda t: [t[0], t[1], *t[2]]),
    st.tuples(st.sampled_from(tuple(ITEMS)), st.sampled_from(("0", "1", "2", "x")),
              st.sampled_from(sum(ITEMS.values(), ())), st.lists(st.sampled_from(("x", "0")), max_size=2))
    .map(lambda t: [t[0], t[1], t[2], *t[3]]),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(paths, values), min_size=1, max_size=3))
def test_overrides_of_a_valid_scene_raise_only_scene_errors(overrides):
    try:
        scene_from_dict(apply_overrides(tiny(), overrides))
    except SceneError as exc:
        assert "\n" not in str(exc)


def test_values_that_used_to_overflow_are_scene_errors():
    for bad in (math.inf, 1e300, 1e-300):
        try:
            scene_from_dict({"particles": [{"position": [0, 0, 1], "diameter": bad, "material": "bronze"}]})
        except SceneError:
            continue
        raise AssertionError(bad)
