"""Fracture along element faces: principal stress, failure criteria, node splitting, fragments."""
from .criteria import Criterion, Fracture, StrengthScaling

__all__ = ["Criterion", "Fracture", "StrengthScaling"]
