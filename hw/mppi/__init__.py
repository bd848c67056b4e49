"""MPPI's own arithmetic on the chip, written once in the dataflow DSL: exp, the reciprocal, the
rollout weights and the weighted average (numpy golden model and RTL from one source)."""

from .exp import exp
from .reciprocal import reciprocal

__all__ = ["exp", "reciprocal"]
