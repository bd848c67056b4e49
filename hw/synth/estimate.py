"""A clock-rate *estimate* for UltraScale+ (xcup) from the LUT levels of a Yosys netlist: not a timing analysis.

No place and route exists for UltraScale+ in the open flow, so ``mppi-accel synth --json`` states a
clock from the deepest register-to-register path's LUT count (:mod:`.depth`)::

    fmax_est = min(F_CAP, 1000 / (T_FIXED + levels * T_LEVEL))   [MHz, ns]

* ``T_LEVEL`` = 0.40 ns per LUT level: one LUT (about 0.1 ns) plus the net to the next (about
  0.3 ns). AMD's UltraScale+ data sheets (DS923 for Virtex UltraScale+, the U55C's family) no
  longer tabulate LUT or net delays (``T_ILO`` is in the 7-series DS18x sheets and only in Vivado's
  timing models for UltraScale+), and we did not find a published figure to cite; 0.1 ns + 0.3 ns
  is our assumption for speed grade -2, typical of a routed LUT-to-LUT hop in Vivado reports.
* ``T_FIXED`` = 0.50 ns: clock-to-out of the launching flip-flop, setup of the capturing one and
  clock uncertainty (assumed, same caveat).
* ``F_CAP`` = 775 MHz: DS923 (v1.20, 2024-08-09, table "DSP48 Slice Switching Characteristics",
  speed grade -2 at VCCINT = 0.85 V) gives ``FMAX`` = 775 MHz for a DSP48E2 with all registers used
  (the same figure the Kintex/Artix UltraScale+ sheets DS922/DS931 give for a global clock tree,
  BUFG, at -2); no estimate goes above it.

Carry chains (``CARRY4`` / ``CARRY8``) and multiplexers on the path are not counted: for the float
adder, whose paths hold long carry chains, the estimate is optimistic. Treat it as a coarse number
for comparing shapes and latencies, not as a timing result; the measured clock rates of this project
are the ECP5 place-and-route ones (``mppi-accel implement``).
"""

__all__ = ["T_LEVEL_NS", "T_FIXED_NS", "F_CAP_MHZ", "xcup_fmax_estimate", "rollout_steps_per_s"]

T_LEVEL_NS = 0.40
T_FIXED_NS = 0.50
F_CAP_MHZ = 775.0


def xcup_fmax_estimate(logic_levels):
    """Estimated UltraScale+ -2 clock (MHz) for a path of ``logic_levels`` LUTs (see the module docstring)."""
    if isinstance(logic_levels, bool) or not isinstance(logic_levels, int) or logic_levels < 0:
        raise ValueError(f"logic levels must be an integer >= 0, not {logic_levels!r}")
    return round(min(F_CAP_MHZ, 1000.0 / (T_FIXED_NS + logic_levels * T_LEVEL_NS)), 1)


def rollout_steps_per_s(fmax_mhz, steps_per_cycle):
    """Rollout steps per second at ``fmax_mhz`` with ``steps_per_cycle`` steps per clock (``None`` if either is)."""
    if fmax_mhz is None or steps_per_cycle is None:
        return None
    return fmax_mhz * 1e6 * steps_per_cycle
