"""Debris settings of a body (frozen, validated)."""
from __future__ import annotations

from dataclasses import dataclass
from ..errors import BadInput, is_integer, is_real, plain


@dataclass(frozen=True, kw_only=True)
class Debris:
    """How a body's most heavily stressed elements turn into particles.

    m: Gaudin-Schuhmann uniformity exponent, in (0, 3].
    dust_ratio: R_dust / R_max, in (0, 1); the mass below R_dust, dust_ratio^m, becomes dust.
    threshold: a tet converts when its equivalent stress passes threshold x its strength (>= 1).
    max_per_element: most particles per converted tet, >= 1.
    min_fragment_tets: fragments of at most this many tets convert too (0: none).
    spread: fraction in [0, 1] of the tet's strain energy given to the particles as outward velocity.
    """

    m: float = 0.8
    dust_ratio: float = 0.1
    threshold: float = 3.0
    max_per_element: int = 64
    min_fragment_tets: int = 1
    spread: float = 0.25

    def __post_init__(self):
        if not (is_real(self.m) and 0.0 < self.m <= 3.0):
            raise BadInput(f"m must be in (0, 3], got {self.m!r}")
        if not (is_real(self.dust_ratio) and 0.0 < self.dust_ratio < 1.0):
            raise BadInput(f"dust_ratio must be in (0, 1), got {self.dust_ratio!r}")
        if not (is_real(self.threshold) and self.threshold >= 1.0):
            raise BadInput(f"threshold must be >= 1, got {self.threshold!r}")
        if not (is_integer(self.max_per_element) and 1 <= self.max_per_element <= 4096):
            raise BadInput(f"max_per_element must be an integer in [1, 4096], got {self.max_per_element!r}")
        if not (is_integer(self.min_fragment_tets) and 0 <= self.min_fragment_tets <= 1000):
            raise BadInput(f"min_fragment_tets must be an integer in [0, 1000], got {self.min_fragment_tets!r}")
        if not (is_real(self.spread) and 0.0 <= self.spread <= 1.0):
            raise BadInput(f"spread must be in [0, 1], got {self.spread!r}")
        plain(self, "m", "dust_ratio", "threshold", "max_per_element", "min_fragment_tets", "spread")
