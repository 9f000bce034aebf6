"""The effect registry: scene name -> what the effect is, what it reads and what it keeps.

A scene's `simulation.effects` is the complete list of what is simulated. Each row below names
the slot the effect fills, in the order the contact model applies them (MercuryDPM
`Interaction::computeForce`, LAMMPS `GranularModel::calculate_forces`):

    body -> rotation -> normal -> adhesion -> tangential -> rolling -> twisting

and everything the rest of the code needs to know about it: the law (a module and class,
imported only when a kernel is built, so this table needs no Taichi), the material properties
it reads, the material-pair coefficients mixed from them once on the host, the per-contact
history it keeps, the energy parts it books, and the effects it builds on or replaces.

Adding a contact law = its module with its law class, one row here, and its tests.
"""

from dataclasses import dataclass

SLOTS = ("body", "rotation", "normal", "adhesion", "tangential", "rolling", "twisting")


@dataclass(frozen=True)
class Coefficient:
    """A material-pair coefficient, mixed on the host from the two materials' properties."""
    name: str                 # field name in the pair table
    rule: str                 # mixing rule, see physics.mixing.RULES
    material_keys: tuple      # properties the rule reads from each material
    unit: str


@dataclass(frozen=True)
class HistoryField:
    """One value a contact remembers from step to step, in each row of the pair. A vector is seen
    from the row's own particle: the partner's row holds its negation."""
    name: str
    unit: str
    meaning: str
    vector: bool = False
    reset: str = "when the contact ends"   # every field so far resets to 0 then


@dataclass(frozen=True)
class Effect:
    name: str
    slot: str
    law: str = ""                      # "module:Class" under physics.effects; "" for none
    material_keys: tuple = ()          # material properties the law reads
    coefficients: tuple = ()           # Coefficient rows
    history: tuple = ()                # HistoryField rows
    energy: tuple = ()                 # energy parts it books (names of summary.energy.parts_*)
    requires: tuple = ()               # effects it builds on
    replaces: tuple = ()               # effects of the same slot whose law it takes over
    summary: str = ""

    def law_class(self):
        """The law's class (imports Taichi)."""
        import importlib

        module, _, cls = self.law.partition(":")
        return getattr(importlib.import_module(f"{__name__}.{module}"), cls)


EFFECTIVE_MODULUS = Coefficient("effective_modulus", "effective_modulus", ("youngs_modulus", "poisson_ratio"), "Pa")

# The two tangential springs share their coefficients and their displacement history.
SPRING_COEFFICIENTS = (
    Coefficient("shear_modulus", "effective_shear_modulus", ("youngs_modulus", "poisson_ratio"), "Pa"),
    Coefficient("friction", "min", ("friction",), "-"))
SPRING_DISPLACEMENT = HistoryField("tangential_displacement", "m", "elastic tangential displacement xi, kept on the "
                                   "tangent plane; F_t = -k_t xi, rescaled on slip (and, in the rescaled "
                                   "spring, on unloading)", vector=True)

EFFECTS = {
    "gravity": Effect(
        "gravity", "body", "gravity:Gravity", ("density",), energy=("gravity",),
        summary="body force m g (paper eq. 14)"),
    "hertz": Effect(
        "hertz", "normal", "hertz:Hertz", ("density", "youngs_modulus", "poisson_ratio"),
        coefficients=(EFFECTIVE_MODULUS,), energy=("elastic",),
        summary="elastic normal force k delta^(3/2) (paper eq. 3-7)"),
    "plasticity": Effect(
        "plasticity", "normal", "plasticity:Thornton", ("yield_stress",),
        coefficients=(EFFECTIVE_MODULUS, Coefficient("yield_stress", "min", ("yield_stress",), "Pa")),
        history=(HistoryField("overlap_max", "m", "largest overlap delta* since the contact began; fixes the "
                              "unloading curve (R_p, delta_p)"),),
        energy=("elastic", "dissipated_plastic"), requires=("hertz",), replaces=("hertz",),
        summary="Thornton elastic-perfectly-plastic loading, elastic unloading (paper eq. 8-11, Thornton 1997)"),
    "adhesion": Effect(
        "adhesion", "adhesion", "adhesion:ConstantPulloff", ("surface_energy",),
        coefficients=(Coefficient("surface_energy", "geometric_mean", ("surface_energy",), "J/m^2"),),
        energy=("adhesion",), requires=("hertz",),
        summary="constant pull-off 3/2 pi R* Gamma while overlapping (paper eq. 12)"),
    "friction": Effect(
        "friction", "tangential", "friction:CoulombCapped", ("friction",),
        coefficients=(Coefficient("friction", "min", ("friction",), "-"),),
        energy=("dissipated_friction",), requires=("hertz",),
        summary="Coulomb sliding mu (F_cn + F_adh) (paper eq. 13)"),
    "rotation": Effect(
        "rotation", "rotation", "rotation:SolidSphere", ("density",), energy=("rotational",),
        summary="angular velocity, I = 2/5 m r^2, torques of the tangential forces and the rolling and twisting couples; contact-point velocity"),
    "tangential_spring": Effect(
        "tangential_spring", "tangential", "tangential_spring:MindlinSpring", ("friction",),
        coefficients=SPRING_COEFFICIENTS, history=(SPRING_DISPLACEMENT,),
        energy=("elastic", "dissipated_friction"), requires=("hertz",),
        summary="incremental tangential spring k_t = 8 G* a, capped at mu (F_cn + F_adh) (Mindlin 1949, Thornton 2013)"),
    "tangential_spring_rescaled": Effect(
        "tangential_spring_rescaled", "tangential", "tangential_spring:RescaledMindlinSpring", ("friction",),
        coefficients=SPRING_COEFFICIENTS,
        history=(SPRING_DISPLACEMENT,
                 HistoryField("tangential_contact_radius", "m", "contact radius a at the last evaluation; xi is "
                              "scaled by a / a_last whenever a shrinks")),
        energy=("elastic", "dissipated_friction"), requires=("hertz",),
        summary="tangential_spring with xi scaled by a / a_last while the contact radius shrinks, so that "
                "unloading cannot raise k_t xi (LAMMPS tangential mindlin_rescale)"),
    "rolling_resistance": Effect(
        "rolling_resistance", "rolling", "rolling_resistance:ConstantTorque", ("rolling_friction",),
        coefficients=(Coefficient("rolling_friction", "min", ("rolling_friction",), "-"),),
        energy=("dissipated_friction",), requires=("hertz", "rotation"),
        summary="torque mu_r R* (F_cn + F_adh) against the relative rolling, never reversing it"),
    "twisting_resistance": Effect(
        "twisting_resistance", "twisting", "twisting_resistance:SlidingTorque", ("friction",),
        coefficients=(Coefficient("friction", "min", ("friction",), "-"),),
        energy=("dissipated_friction",), requires=("hertz", "rotation"),
        summary="torque 3 pi/16 mu a (F_cn + F_adh) against the relative spin about the normal, never reversing it"),
}


def slot_laws(effects):
    """slot -> the Effect whose law fills it, for a list of effect names (validated first).

    An effect that `replaces` another takes its slot; two effects left in one slot are an error."""
    effects = tuple(effects)
    replaced = {r for name in effects for r in EFFECTS[name].replaces}
    chosen = {}
    for name in effects:
        if name in replaced:
            continue
        effect = EFFECTS[name]
        if effect.slot in chosen:
            other = chosen[effect.slot].name
            raise ValueError(f"effects {other!r} and {name!r} both fill the {effect.slot} slot; list only one")
        chosen[effect.slot] = effect
    return chosen


def coefficients(effects):
    """The pair-table coefficients the enabled effects read, each once, in registry order."""
    out = {}
    for name in EFFECTS:
        if name in effects:
            for c in EFFECTS[name].coefficients:
                out.setdefault(c.name, c)
    return tuple(out.values())


def history_fields(effects):
    """The per-contact history of the enabled effects (possibly empty)."""
    return tuple(h for name in EFFECTS if name in effects for h in EFFECTS[name].history)
