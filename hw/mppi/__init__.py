"""MPPI's own arithmetic on the chip, written once in the dataflow DSL: exp, the reciprocal, the
rollout weights and the weighted average (numpy golden model and RTL from one source).

``exp`` (:mod:`.exp`), ``reciprocal`` (:mod:`.reciprocal`), the weights (:mod:`.weights`), the
weighted average in its fixed accumulation order and :class:`MppiResult` (:mod:`.average`), test
vectors for the datapath check (:mod:`.vectors`).
"""

from .exp import exp
from .reciprocal import reciprocal
from .weights import WEIGHTINGS, batch_weights, check_weighting, cost_extrema, rollout_weight, weight_fn
from .average import ACC_INTERLEAVE, MppiResult, mppi_reduce, weighted_average

__all__ = ["exp", "reciprocal", "WEIGHTINGS", "batch_weights", "check_weighting", "cost_extrema",
           "rollout_weight", "weight_fn", "ACC_INTERLEAVE", "MppiResult", "mppi_reduce", "weighted_average"]
