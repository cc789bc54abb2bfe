"""Fracture along element faces: cohesive crack faces or the brittle node split, failure criteria, fragments."""
from .criteria import Criterion, Fracture, FractureModel, StrengthScaling

__all__ = ["Criterion", "Fracture", "FractureModel", "StrengthScaling"]
