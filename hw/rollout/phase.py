"""Hardware helpers of folded arrays: the phase counter and values that travel beside a folded datapath.

Every :class:`hw.dataflow.FoldedDatapath` counts its phase ``0 .. ii-1`` from reset; the scheduler,
the stages and the terminal stage of a folded array each keep a copy of that count
(:func:`phase_counter`, reset-only like the datapaths', never rewound by ``start``), so they agree
with the datapaths on every cycle without a port into them (see :mod:`.timing`).
"""

from amaranth.hdl import Mux, Signal

__all__ = ["phase_counter", "strided_delay", "delay", "check_phase"]


def check_phase(datapath, ii, what):
    """``ValueError`` unless ``datapath`` (a compiled datapath or its black box) takes input sets at the
    phase ``ii`` the caller counts: its :class:`hw.dataflow.compile.DatapathSignature` says which
    (1 spatial, a folded datapath's II). A datapath with another signature is not checked."""
    expected = getattr(getattr(datapath, "signature", None), "ii", None)
    if expected is not None and expected != ii:
        raise ValueError(f"{what} counts its phase modulo {ii}, but its datapath takes input sets every "
                         f"{expected} cycles from reset")


def phase_counter(m, ii, name="phase"):
    """A signal counting ``0 .. ii-1`` from reset, as every folded datapath's phase does (``ii >= 2``)."""
    phase = Signal(range(ii), name=name)
    m.d.sync += phase.eq(Mux(phase == ii - 1, 0, phase + 1))
    return phase


def strided_delay(m, value, enable, ii, cycles, name):
    """``value``, present in the cycles ``enable`` is high (one every ``ii`` cycles), read ``cycles``
    later: a chain of ``ceil(cycles / ii)`` registers shifted on ``enable``, tapped at entry
    ``(cycles - 1) // ii`` (as the folded datapath stores its live values), instead of ``cycles``
    registers. The tap holds the value from 1 + j * ii to (j + 1) * ii cycles after it entered."""
    if cycles == 0:
        return value
    regs = [Signal(len(value), name=f"{name}_s{j}", reset_less=True) for j in range((cycles - 1) // ii + 1)]
    with m.If(enable):
        m.d.sync += [dst.eq(src) for dst, src in zip(regs, [value] + regs[:-1])]
    return regs[-1]


def delay(m, value, cycles, name, reset_less=False):
    """``value`` ``cycles`` cycles later, through a plain shift register."""
    for k in range(cycles):
        reg = Signal(len(value), name=f"{name}_d{k + 1}", reset_less=reset_less)
        m.d.sync += reg.eq(value)
        value = reg
    return value
