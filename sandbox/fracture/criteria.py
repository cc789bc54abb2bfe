"""Fracture settings and per-element strengths (host side, numpy).

Criteria (SEED.md section 4) reduce a node's stress to an equivalent stress compared with its strength:
    RANKINE            s1                                    (largest principal stress)
    TRESCA             s1 - s3                               (twice the largest shear stress)
    VON_MISES          sqrt(((s1-s2)^2 + (s2-s3)^2 + (s3-s1)^2) / 2)
    SEPARATION_TENSOR  largest eigenvalue of O'Brien & Hodgins' (1999) separation tensor over the
                       node's effective area (lumped volume)^(2/3), so that it is a stress.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from ..errors import BadInput, is_integer, is_real, plain


class Criterion(enum.Enum):
    RANKINE = 0
    TRESCA = 1
    VON_MISES = 2
    SEPARATION_TENSOR = 3


SPECTRAL = 8   # the screen's measure for cohesive and crushing checks, max(s1, -s3) (beside Criterion's values)


class FractureModel(enum.Enum):
    """COHESIVE: extrinsic linear cohesive crack faces that spend the material's fracture energy G_f per
    unit crack area (Camacho & Ortiz 1996; Ortiz & Pandolfi 1999), the default.
    BRITTLE: the talk's zero-energy node split by one of the four criteria (SEED.md section 4), kept
    for the resolution experiment."""

    COHESIVE = "cohesive"
    BRITTLE = "brittle"


class StrengthScaling(enum.Enum):
    """NONE: the material's tensile strength at every resolution (the talk's experiment).
    CRACK_BAND: sigma_c(h) = min(f_t, sqrt(2 E G_f / h)) per element size h: an element coarser than
    2 l_ch (l_ch = E G_f / f_t^2, the characteristic length) would store more than G_f per crack area at
    f_t, so its strength is lowered to release exactly G_f (Bazant & Oh 1983); finer elements keep f_t,
    since raising it above f_t would make every split inject energy (FRACTURE.md, F1)."""

    NONE = "none"
    CRACK_BAND = "crack_band"


@dataclass(frozen=True, kw_only=True)
class Fracture:
    """How a body breaks.

    model: FractureModel.COHESIVE (cohesive crack faces, needs the material's fracture_energy), BRITTLE,
        or None (the default): COHESIVE where the material has a fracture_energy (every preset does) and
        the scaling is NONE, else BRITTLE (see `resolved_model`).
    criterion: BRITTLE: which equivalent stress is compared with the strength. (COHESIVE faces activate
        on their effective traction.)
    scaling: BRITTLE: StrengthScaling.NONE or CRACK_BAND. (The cohesive law regularises by itself.)
    direction_jitter: BRITTLE: the crack normal is tilted by up to this many degrees, in [0, 90] (seeded).
        (COHESIVE cracks follow element faces.)
    strength_spread: coefficient of variation of a Weibull strength, in [0, 1) (0: uniform); per tet
        (BRITTLE) or per interior face (COHESIVE).
    check_every: substeps between fracture checks, >= 1.
    """

    model: FractureModel | None = None
    criterion: Criterion = Criterion.RANKINE
    scaling: StrengthScaling = StrengthScaling.NONE
    direction_jitter: float = 0.0
    strength_spread: float = 0.0
    check_every: int = 1

    def __post_init__(self):
        if self.model is not None and not isinstance(self.model, FractureModel):
            raise BadInput(f"model must be a sandbox.FractureModel (COHESIVE or BRITTLE) or None, got {self.model!r}")
        if self.model is FractureModel.COHESIVE and self.scaling is not StrengthScaling.NONE:
            raise BadInput("scaling applies to FractureModel.BRITTLE only: the cohesive law spends G_f per "
                           "crack area at any element size (use model=sandbox.FractureModel.BRITTLE)")
        if not isinstance(self.criterion, Criterion):
            raise BadInput(f"criterion must be a sandbox.Criterion, got {self.criterion!r}")
        if not isinstance(self.scaling, StrengthScaling):
            raise BadInput(f"scaling must be a sandbox.StrengthScaling, got {self.scaling!r}")
        if not (is_real(self.direction_jitter) and 0.0 <= self.direction_jitter <= 90.0):
            raise BadInput(f"direction_jitter must be in [0, 90] degrees, got {self.direction_jitter!r}")
        if not (is_real(self.strength_spread) and 0.0 <= self.strength_spread < 1.0):
            raise BadInput(f"strength_spread must be in [0, 1), got {self.strength_spread!r}")
        if not (is_integer(self.check_every) and 1 <= self.check_every <= 10_000):
            raise BadInput(f"check_every must be an integer in [1, 10000], got {self.check_every!r}")
        plain(self, "direction_jitter", "strength_spread", "check_every")


def resolved_model(fracture: Fracture | None, material) -> FractureModel | None:
    """The model a body breaks by: its Fracture's, or by default COHESIVE when the material has a
    fracture_energy and no strength scaling is asked for, else BRITTLE. None: unbreakable."""
    if fracture is None:
        return None
    if fracture.model is not None:
        return fracture.model
    if material.fracture_energy is None or fracture.scaling is not StrengthScaling.NONE:
        return FractureModel.BRITTLE
    return FractureModel.COHESIVE


def element_size(volume: np.ndarray) -> np.ndarray:
    """Edge length of the regular tet of the same volume: h = (6 sqrt(2) V)^(1/3) [m]."""
    return np.cbrt(6.0 * math.sqrt(2.0) * volume)


def crack_band_strength(material, volume: np.ndarray) -> np.ndarray:
    """sigma_c(h) = min(f_t, sqrt(2 E G_f / h)) [Pa] per tet."""
    if material.fracture_energy is None:
        raise BadInput(f"StrengthScaling.CRACK_BAND needs the material's fracture_energy "
                         f"(material {material.name!r} has None)")
    return np.minimum(material.tensile_strength,
                      np.sqrt(2.0 * material.E * material.fracture_energy / element_size(volume)))


def weibull_shape(cov: float) -> float:
    """Weibull modulus k whose coefficient of variation is `cov`, by bisection on
    cov^2 = Gamma(1 + 2/k) / Gamma(1 + 1/k)^2 - 1 (decreasing in k)."""
    def cv(k):
        return math.sqrt(math.exp(math.lgamma(1 + 2 / k) - 2 * math.lgamma(1 + 1 / k)) - 1)

    lo, hi = 0.1, 500.0
    for _ in range(100):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if cv(mid) > cov else (lo, mid)
    return math.sqrt(lo * hi)


def tet_strengths(fracture: Fracture | None, material, volume: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Per-tet critical stress [Pa]: inf when unbreakable; scaled and spread as `fracture` says."""
    if fracture is None or not math.isfinite(material.tensile_strength):
        return np.full(len(volume), math.inf)
    if fracture.scaling is StrengthScaling.CRACK_BAND:
        base = crack_band_strength(material, volume)
    else:
        base = np.full(len(volume), float(material.tensile_strength))
    if fracture.strength_spread > 0:
        k = weibull_shape(fracture.strength_spread)
        # Unit-mean Weibull samples: scale 1 / Gamma(1 + 1/k).
        base = base * rng.weibull(k, size=len(volume)) / math.gamma(1 + 1 / k)
    return base
