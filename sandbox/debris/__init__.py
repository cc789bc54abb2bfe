"""Debris: the most heavily stressed elements become particles sized by the Gaudin-Schuhmann law."""
from .config import Debris

__all__ = ["Debris"]
