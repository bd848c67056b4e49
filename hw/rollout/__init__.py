"""The rollout hardware: stages of size S, pipelines of K stages, the array of P pipelines.

Parts of the array top (:mod:`.array`): register file (:mod:`.regfile`), input loader
(:mod:`.loader`), scheduler (:mod:`.scheduler`), cost arbiter (:mod:`.arbiter`); their typed
interfaces in :mod:`.interfaces`; :mod:`.assemble` builds the tree, :mod:`.emit` writes its Verilog.
"""

from .emit import ArrayDesign, build_array, write_array
from .array import RolloutArray, ERR_START, ERR_OVERFLOW, ERR_BUSY, ERR_LOST, ERR_INDEX, error_names
from .assemble import assemble_array

__all__ = ["ArrayDesign", "build_array", "write_array", "assemble_array", "RolloutArray", "ERR_START",
           "ERR_OVERFLOW", "ERR_BUSY", "ERR_LOST", "ERR_INDEX", "error_names"]
