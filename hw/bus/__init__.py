"""Standard bus interfaces around the rollout array: AXI4-Lite registers, AXI4-Stream data."""

from .axil import DECERR, OKAY, SLVERR, AxiLiteSlave
from .regmap import RegisterMap
from .top import AxiTop

__all__ = ["AxiLiteSlave", "AxiTop", "RegisterMap", "OKAY", "SLVERR", "DECERR"]
