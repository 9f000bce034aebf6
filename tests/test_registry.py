"""The effect registry is complete and consistent: every row's law, coefficients and history exist."""

import pytest

from taichi_dem.physics import mixing
from taichi_dem.physics.effects import EFFECTS, SLOTS, Effect, coefficients, history_fields, slot_laws
from taichi_dem.scene.materials import MATERIAL_KEYS

SLOT_METHODS = {"body": ("force", "energy"), "rotation": ("inverse_inertia", "pair_arm", "wall_arm"),
                "normal": ("force", "stored_energy", "dissipated_energy", "contact_radius"),
                "adhesion": ("pulloff_force", "energy"), "tangential": ("force", "stored_energy"),
                "rolling": ("torque",), "twisting": ("torque",)}


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_every_row_names_a_law_with_its_slot_methods(name):
    effect = EFFECTS[name]
    assert effect.slot in SLOTS
    law = effect.law_class()
    for method in SLOT_METHODS[effect.slot]:
        assert callable(getattr(law, method)), f"{effect.law} lacks {method}"
    assert set(effect.material_keys) <= set(MATERIAL_KEYS)
    for c in effect.coefficients:
        assert c.rule in mixing.RULES and set(c.material_keys) <= set(MATERIAL_KEYS)
    assert set(effect.requires) <= set(EFFECTS) and set(effect.replaces) <= set(EFFECTS)


def test_plasticity_takes_the_normal_slot_and_brings_its_history():
    laws = slot_laws(["hertz", "gravity", "plasticity", "adhesion", "friction"])
    assert laws["normal"].name == "plasticity"
    assert {s: e.name for s, e in laws.items()} == {"body": "gravity", "normal": "plasticity",
                                                  "adhesion": "adhesion", "tangential": "friction"}
    assert [f.name for f in history_fields(["hertz", "plasticity"])] == ["overlap_max"]
    assert history_fields(["hertz", "friction"]) == ()
    assert [c.name for c in coefficients(["hertz", "plasticity"])] == ["effective_modulus", "yield_stress"]


def test_two_laws_in_one_slot_are_refused(monkeypatch):
    monkeypatch.setitem(EFFECTS, "other_friction", Effect("other_friction", "tangential", "friction:CoulombCapped",
                                                          requires=("hertz",)))
    with pytest.raises(ValueError, match="tangential slot"):
        slot_laws(["hertz", "friction", "other_friction"])
    from taichi_dem import SceneError, scene_from_dict

    raw = {"simulation": {"effects": ["hertz", "friction", "other_friction"]},
           "particles": [{"position": [0, 0, 0], "diameter": 5e-5, "material": "bronze"}]}
    with pytest.raises(SceneError, match="both fill the tangential slot"):
        scene_from_dict(raw)


def test_mixing_rules_against_hand_values():
    from taichi_dem.scene.parse import Material

    a = Material("a", 8800.0, 110e9, 0.33, 1e9, 1.2, 0.2)
    b = Material("b", 2500.0, 63e9, 0.24, 0.5e9, 0.3, 0.3)
    tables = mixing.mix([a, b], ["hertz", "plasticity", "adhesion", "friction"])
    e_star = 1.0 / ((1 - 0.33 ** 2) / 110e9 + (1 - 0.24 ** 2) / 63e9)
    assert tables["effective_modulus"][0, 1] == pytest.approx(e_star, rel=1e-14)
    assert tables["yield_stress"][1, 0] == 0.5e9
    assert tables["surface_energy"][0, 1] == pytest.approx((1.2 * 0.3) ** 0.5, rel=1e-14)
    assert tables["friction"][0, 1] == 0.2
