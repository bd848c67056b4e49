"""Rollout engines the MPPI host talks to; :class:`GoldenEngine` is the numpy golden model.

The engine interface (``costs(x0, U, params) -> J``, ``cfg``, ``close()``, context manager) and the
batch check live in :mod:`hw.engine_protocol`, shared with :class:`sim.engines.RTLEngine`, which has
the same interface and returns the same bits.
"""

from hw.config import ArrayConfig
from hw.engine_protocol import EngineBase, check_batch
from hw.kernel.golden import rollout_costs
from hw.mppi.average import mppi_reduce
from hw.mppi.weights import check_weighting

from .mppi.onchip import SamplingParams, onchip_inputs

__all__ = ["GoldenEngine", "check_batch"]


class GoldenEngine(EngineBase):
    """Rollout costs from the numpy golden model (vectorised over rollouts, float32, bit-exact).

    The model is built from ``cfg`` (its vehicle included), exactly as the RTL of ``cfg`` is.
    """

    def __init__(self, cfg=ArrayConfig()):
        super().__init__(cfg)

    def costs(self, x0, u_seq, params):
        """J (N,) float32 for x0 (nx,) float32, U (N, H, nu) float32 and params (see :mod:`hw.engine_protocol`)."""
        x0, u_seq, p = self.check_batch(x0, u_seq, params)
        return rollout_costs(self.model, x0, u_seq, p)

    def costs_sampled(self, x0, nominal, sp, params, n):
        """J (n,) float32 of the n rollouts an on-chip sampling array draws around ``nominal`` (H, nu)
        float32 with ``sp`` (:class:`host.mppi.SamplingParams`): :meth:`costs` of :func:`onchip_inputs`.
        Works for any ``cfg`` (the inputs do not depend on the shape or the sampling source)."""
        return self.costs(x0, self._sampled_inputs(x0, nominal, sp, params, n), params)

    def _sampled_inputs(self, x0, nominal, sp, params, n):
        """The checked batch's on-chip inputs (n, H, nu) float32; errors before any work."""
        if not isinstance(sp, SamplingParams):
            raise TypeError(f"sp must be a host.mppi.SamplingParams, not {type(sp).__name__}")
        x0, nominal, _, _, n = self.check_sampled_batch(x0, nominal, sp, params, n)
        return onchip_inputs(self.cfg, sp, nominal, n)

    def mppi_step(self, x0, nominal, sp, params, n, weighting="normalized", h=20.0, lam=1.0):
        """One whole MPPI iteration as the chip does it: :class:`hw.mppi.average.MppiResult`.

        The inputs are drawn on chip (:func:`host.mppi.onchip_inputs` of ``sp``, ``nominal`` (H, nu)
        float32 and ``n``), their costs are the golden costs, the weights (``weighting`` =
        ``"normalized"`` with ``h``, or ``"lambda"`` with ``lam``; :mod:`hw.mppi.weights`) and u*
        (:mod:`hw.mppi.average`) are float32, in the order the averaging hardware uses.
        A bad weighting, h or lam raises ``ValueError`` before any work.
        """
        check_weighting(weighting, h, lam)
        u_seq = self._sampled_inputs(x0, nominal, sp, params, n)
        return mppi_reduce(self.costs(x0, u_seq, params), u_seq, nominal, weighting, h, lam)
