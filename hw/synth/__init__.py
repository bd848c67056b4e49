"""Synthesis estimates with open-source Yosys for the AMD/Xilinx Alveo U55C (UltraScale+, xcu55c).

:func:`synthesize` runs Yosys's ``synth_xilinx -family xcup`` out of context on a design given as
units (:class:`SynthUnit`: Verilog files, module, instance count), flat or module by module, caches
results by content hash under ``build/synth/cache/`` and reports LUT/FF/CARRY/DSP/BRAM/URAM counts,
their share of the xcu55c and the logic depth between registers. :mod:`.cores` tabulates the float
cores, :mod:`.array` the rollout array. :mod:`.implement` places and routes on Lattice ECP5 (Yosys
``synth_ecp5`` + nextpnr-ecp5, :mod:`.ecp5`, :mod:`.nextpnr`) for measured clock rates;
:mod:`.estimate` gives the UltraScale+ clock *estimate* from LUT levels.
"""

from .device import XCU55C, percentages
from .flow import MODES, SynthUnit, synthesize, synthesize_unit

__all__ = ["XCU55C", "percentages", "MODES", "SynthUnit", "synthesize", "synthesize_unit"]
