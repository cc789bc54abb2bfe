"""Materials: elastic constants, strengths and colours, in SI units, with presets.

Lame constants use the corrected formula of the source talk (SEED.md section 3):
    lambda = E nu / ((1 + nu)(1 - 2 nu)),   mu = E / (2 (1 + nu)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from .errors import BadInput, is_real, plain

Color = tuple[float, float, float]


def _check_color(name: str, value) -> None:
    try:
        ok = not isinstance(value, str) and len(value) == 3 and all(0.0 <= float(c) <= 1.0 for c in value)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise BadInput(f"{name} must be three floats in [0, 1], got {value!r}")


# Damping on elements far smaller than their body's typical one (slivers: top frequency omega_e over
# SMALL_ELEMENT times that of a regular element of the body's mean volume), where Kelvin-Voigt damping
# (sigma_d = beta C eps') would overdamp their own top modes (zeta_e = beta omega_e / 2 > KELVIN_VOIGT_ZETA)
# and cut the explicit step as 2 / (beta omega_e^2), relaxes over tau = DAMPING_RELAXATION x beta (a
# Maxwell branch: tau sigma_d' + sigma_d = beta C eps'), which at most stiffens those modes by
# 1 + beta / tau = 1.5: their step stays at 2 / (omega_e sqrt(1.5)), 82% of their undamped limit.
KELVIN_VOIGT_ZETA = 0.225
SMALL_ELEMENT = 2.0
DAMPING_RELAXATION = 2.0


@dataclass(frozen=True, kw_only=True)
class Material:
    """An isotropic, linear-elastic material.

    E: Young's modulus [Pa], > 0.  nu: Poisson's ratio, in (-1, 0.5).  density [kg/m^3], > 0.
    tensile_strength, compressive_strength [Pa], > 0 (infinity: never breaks).
    fracture_energy: G_f [J/m^2], > 0, or None when unknown (crack-band scaling then refuses).
    damping: stiffness-proportional coefficient beta [s], >= 0: the damping stress is beta times the
        stress of the strain rate, so a mode of angular frequency omega gets the damping ratio
        zeta = beta omega / 2 (Rayleigh). On slivers, where this would overdamp their own top modes and
        set the step (see KELVIN_VOIGT_ZETA), the stress relaxes over tau = DAMPING_RELAXATION x beta (a
        standard linear solid, zeta = (beta omega / 2) / (1 + (tau omega)^2): Rayleigh's within 5% below
        omega = 0.11 / beta, 9 kHz for concrete).
    restitution, friction: contact coefficients in [0, 1] and [0, 10]; a contact between two materials
        uses the geometric means.
    color, interior_color: sRGB in [0, 1] of the outer surface and of fresh crack faces.

    >>> Material(E=1e6, nu=0.3, density=1000.0).mu
    384615.3846153846
    """

    E: float
    nu: float
    density: float
    tensile_strength: float = math.inf
    compressive_strength: float = math.inf
    fracture_energy: float | None = None
    damping: float = 1e-6
    restitution: float = 0.3
    friction: float = 0.5
    color: Color = (0.7, 0.7, 0.7)
    interior_color: Color = (0.5, 0.5, 0.5)
    name: str = "custom"

    def __post_init__(self):
        def positive(field: str, value) -> None:
            if not (is_real(value) and value > 0 and not math.isnan(value)):
                raise BadInput(f"{field} must be a number > 0, got {value!r}")

        positive("E", self.E)
        if not math.isfinite(self.E):
            raise BadInput(f"E must be finite, got {self.E!r}")
        if not (is_real(self.nu) and -1.0 < self.nu < 0.5):
            raise BadInput(f"nu must be in (-1, 0.5), got {self.nu!r}")
        positive("density", self.density)
        if not math.isfinite(self.density):
            raise BadInput(f"density must be finite, got {self.density!r}")
        positive("tensile_strength", self.tensile_strength)
        positive("compressive_strength", self.compressive_strength)
        if self.fracture_energy is not None:
            positive("fracture_energy", self.fracture_energy)
        if not (is_real(self.damping) and 0.0 <= self.damping < 1.0):
            raise BadInput(f"damping must be in [0, 1) s, got {self.damping!r}")
        if not (is_real(self.restitution) and 0.0 <= self.restitution <= 1.0):
            raise BadInput(f"restitution must be in [0, 1], got {self.restitution!r}")
        if not (is_real(self.friction) and 0.0 <= self.friction <= 10.0):
            raise BadInput(f"friction must be in [0, 10], got {self.friction!r}")
        _check_color("color", self.color)
        _check_color("interior_color", self.interior_color)
        if not isinstance(self.name, str) or not self.name:
            raise BadInput(f"name must be a non-empty string, got {self.name!r}")
        plain(self, "E", "nu", "density", "tensile_strength", "compressive_strength", "fracture_energy", "damping",
              "restitution", "friction")

    @property
    def lame_lambda(self) -> float:
        """First Lame constant [Pa]: E nu / ((1 + nu)(1 - 2 nu))."""
        return self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))

    @property
    def mu(self) -> float:
        """Shear modulus, the second Lame constant [Pa]: E / (2 (1 + nu))."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def p_wave_speed(self) -> float:
        """Dilatational wave speed [m/s]: sqrt((lambda + 2 mu) / rho)."""
        return math.sqrt((self.lame_lambda + 2.0 * self.mu) / self.density)

    @property
    def breakable(self) -> bool:
        return math.isfinite(self.tensile_strength) or math.isfinite(self.compressive_strength)


# Presets. Values are typical handbook figures; each names its source.

CONCRETE = Material(
    # Normal-strength concrete C30/37: E_cm 33 GPa, f_ctm 2.9 MPa, f_ck 30 MPa, G_F ~ 140 J/m^2
    # (fib Model Code 2010, 5.1.4-5.1.7); density 2400 kg/m^3 (EN 1991-1-1 table A.1).
    name="concrete", E=33e9, nu=0.2, density=2400.0, tensile_strength=2.9e6,
    compressive_strength=30e6, fracture_energy=140.0, damping=2e-6, restitution=0.2, friction=0.6,
    color=(0.62, 0.60, 0.56), interior_color=(0.80, 0.76, 0.66),
)
GLASS = Material(
    # Soda-lime float glass: E 70 GPa, nu 0.22, 2500 kg/m^3 (EN 572-1); design tensile strength
    # ~45 MPa (EN 16612 f_g;k); K_Ic 0.75 MPa m^0.5 gives G_c = K_Ic^2 / E ~ 8 J/m^2.
    name="glass", E=70e9, nu=0.22, density=2500.0, tensile_strength=45e6,
    compressive_strength=1.0e9, fracture_energy=8.0, damping=5e-7,
    color=(0.70, 0.85, 0.90), interior_color=(0.85, 0.95, 1.00),
)
GRANITE = Material(
    # Granite: E 50 GPa, nu 0.25, 2700 kg/m^3, tensile (Brazilian) 10 MPa, UCS 200 MPa,
    # K_Ic 1.5 MPa m^0.5 -> G_c ~ 45 J/m^2 (Goodman, Introduction to Rock Mechanics, 1989, tables 3.1, 3.2).
    name="granite", E=50e9, nu=0.25, density=2700.0, tensile_strength=10e6,
    compressive_strength=200e6, fracture_energy=45.0, damping=1e-6,
    color=(0.55, 0.52, 0.52), interior_color=(0.78, 0.72, 0.70),
)
CERAMIC = Material(
    # 96% alumina: E 300 GPa, nu 0.21, 3720 kg/m^3, flexural 330 MPa, compressive 2.1 GPa,
    # K_Ic 3.5 MPa m^0.5 -> G_c ~ 40 J/m^2 (CoorsTek AD-96 data sheet).
    name="ceramic", E=300e9, nu=0.21, density=3720.0, tensile_strength=330e6,
    compressive_strength=2.1e9, fracture_energy=40.0, damping=2e-7,
    color=(0.92, 0.90, 0.86), interior_color=(0.98, 0.97, 0.95),
)
ICE = Material(
    # Freshwater ice near -10 C: E 9 GPa, nu 0.33, 917 kg/m^3, tensile 1 MPa, compressive 5 MPa,
    # K_Ic 0.1 MPa m^0.5 -> G_c ~ 1 J/m^2 (Schulson, Eng. Fract. Mech. 68, 2001).
    name="ice", E=9e9, nu=0.33, density=917.0, tensile_strength=1.0e6,
    compressive_strength=5.0e6, fracture_energy=1.1, damping=2e-6,
    color=(0.80, 0.90, 0.97), interior_color=(0.92, 0.97, 1.00),
)
STEEL = Material(
    # Structural steel: E 200 GPa, nu 0.3, 7850 kg/m^3 (EN 1993-1-1, 3.2.6). Unbreakable by default.
    name="steel", E=200e9, nu=0.3, density=7850.0, damping=1e-6, restitution=0.5, friction=0.4,
    color=(0.56, 0.58, 0.62), interior_color=(0.75, 0.76, 0.78),
)
RUBBER = Material(
    # Natural rubber (soft): small-strain E ~2 MPa, nu 0.45 (kept below 0.5 for the explicit step),
    # 1100 kg/m^3, tensile ~20 MPa (Gent, Engineering with Rubber, 3rd ed., ch. 1).
    name="rubber", E=2e6, nu=0.45, density=1100.0, tensile_strength=20e6,
    compressive_strength=math.inf, fracture_energy=1.0e4, damping=1e-4, restitution=0.8, friction=0.9,
    color=(0.15, 0.15, 0.16), interior_color=(0.25, 0.24, 0.22),
)
JELLY = Material(
    # Gelatin gel (~5 wt%): E ~10 kPa, nu 0.45, 1050 kg/m^3, fracture stress ~20 kPa,
    # G_c ~ 1 J/m^2 (Czerner et al., Soft Matter 2016; Forte et al., Food Hydrocoll. 2015).
    name="jelly", E=1e4, nu=0.45, density=1050.0, tensile_strength=2e4,
    compressive_strength=2e5, fracture_energy=1.0, damping=1e-3,
    color=(0.85, 0.20, 0.25), interior_color=(0.95, 0.45, 0.45),
)

SOIL = Material(
    # Dense sand / stiff clay: E ~150 MPa, nu 0.3, 1800 kg/m^3 (P-wave impedance rho c ~ 0.6 MRayl), a
    # cohesion-like tensile strength ~10 kPa, compressive ~300 kPa (Das, Principles of Geotechnical
    # Engineering, 7th ed., tables 2.8 and 11.7). Meant for `add_ground(material=SOIL)`.
    name="soil", E=150e6, nu=0.3, density=1800.0, tensile_strength=1e4, compressive_strength=3e5,
    fracture_energy=10.0, damping=1e-3, restitution=0.0, friction=0.6,
    color=(0.45, 0.36, 0.26), interior_color=(0.40, 0.31, 0.22),
)

PRESETS = {m.name: m for m in (CONCRETE, GLASS, GRANITE, CERAMIC, ICE, STEEL, RUBBER, JELLY, SOIL)}


def srgb_to_linear(c) -> np.ndarray:
    """sRGB colour components in [0, 1] to linear light (IEC 61966-2-1): what shading and debris tints use."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
