"""Host-side MPPI: cost parameters, sampling, weighting and averaging; engine-agnostic."""

from .controller import AVERAGING_MODES, MPPIConfig, MPPIController, StepInfo
from .cost_params import CostParams, NO_BOX
from .disturbance import DisturbanceObserver
from .guide import detour_reference, segment_hits_box
from .integral import ReferenceIntegrator
from .onchip import SamplingParams, onchip_inputs
from .sampling import SAMPLING_MODES, nominal_sequence, sample_inputs
from .smoothing import SequenceSmoother, savitzky_golay_coefficients
from .weights import WEIGHTINGS, rollout_weights, weighted_sequence

__all__ = ["AVERAGING_MODES", "CostParams", "NO_BOX", "MPPIConfig", "MPPIController", "StepInfo", "ReferenceIntegrator", "DisturbanceObserver", "detour_reference",
           "segment_hits_box", "SamplingParams", "onchip_inputs", "SAMPLING_MODES",
           "nominal_sequence", "sample_inputs", "SequenceSmoother", "savitzky_golay_coefficients", "WEIGHTINGS", "rollout_weights", "weighted_sequence"]
