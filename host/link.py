"""Bytes on the host-chip link per control step, each direction, counted from the register map.

One control step is one batch through the AXI top (:mod:`hw.bus.regmap`, :mod:`hw.bus.top`). What
the controller sends and receives in each mode (:data:`LINK_MODES`):

``host_sampling``     N, x0, params, CTRL/STATUS; N rollouts' input beats; N cost beats back.
``onchip_sampling``   N, x0, params, the sampling words, CTRL/STATUS; one rollout's (the nominal); N cost beats back.
``onchip_averaging``  as ``onchip_sampling`` plus the averaging registers (AVG_ENABLE, AVG_MODE,
                      AVG_TEMPERATURE, written every batch by the engine); u* back
                      (H x nu words and j_min, j_max, weight_sum, finite), no costs.

Every count is the shape's :class:`hw.layout.HostLayout`'s. Sizes: a register write is one
32-bit word (:data:`REGISTER_BYTES`, the address phase not counted); an input beat is K x nu
float32, S beats a rollout (``s_axis_u``, H x nu float32 in all); a cost beat and a u* result word
are one 64-bit ``m_axis_cost`` beat each (:data:`STREAM_BEAT_BYTES`). Control words: CTRL = START |
IRQ_EN and STATUS = DONE (clear); completion is signalled by ``irq``, so no status is polled and
nothing is read over AXI4-Lite. The cost parameters are written every step (the reference moves
with the integral action and the guide).
"""

from dataclasses import dataclass, replace

from hw.kernel import get_model
from hw.layout import HostLayout

__all__ = ["LINK_MODES", "LinkBytes", "link_bytes", "link_mode", "REGISTER_BYTES", "STREAM_BEAT_BYTES",
           "CONTROL_WRITES"]

LINK_MODES = ("host_sampling", "onchip_sampling", "onchip_averaging")
REGISTER_BYTES = 4
STREAM_BEAT_BYTES = 8
#: CTRL = START | IRQ_EN, then STATUS = DONE to clear it.
CONTROL_WRITES = 2


@dataclass(frozen=True)
class LinkBytes:
    """Bytes of one control step: ``to_chip`` and ``from_chip`` map each part to its bytes."""

    to_chip: dict
    from_chip: dict

    @property
    def to_chip_total(self):
        return sum(self.to_chip.values())

    @property
    def from_chip_total(self):
        return sum(self.from_chip.values())


def link_mode(sampling_source, averaging="host"):
    """The :data:`LINK_MODES` entry of a controller's ``sampling_source`` and ``averaging``."""
    if averaging == "onchip":
        if sampling_source != "onchip":
            raise ValueError(f"averaging 'onchip' needs sampling_source 'onchip', not {sampling_source!r}")
        return "onchip_averaging"
    return {"host": "host_sampling", "onchip": "onchip_sampling"}[sampling_source]


def link_bytes(cfg, mode, n):
    """:class:`LinkBytes` of one control step of ``n`` rollouts on array ``cfg`` in ``mode``.

    Raises
    ------
    ValueError
        ``mode`` is not one of :data:`LINK_MODES`, or ``n`` is not an integer in 1..cfg.max_rollouts.
    """
    if mode not in LINK_MODES:
        raise ValueError(f"link mode {mode!r} unknown; expected one of {', '.join(LINK_MODES)}")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= cfg.max_rollouts:
        raise ValueError(f"n = {n!r} rollouts; the array takes 1 to {cfg.max_rollouts}")
    model = get_model(cfg.model)
    onchip, averaged = mode != "host_sampling", mode == "onchip_averaging"
    shape = replace(cfg, sampling="onchip" if onchip else "host", averaging="onchip" if averaged else "host")
    layout = HostLayout.of(shape, model.nx, model.nu, model.params.size)
    to_chip = {"N": REGISTER_BYTES, "x0": REGISTER_BYTES * layout.nx, "params": REGISTER_BYTES * layout.n_params}
    if onchip:
        to_chip["sampling"] = REGISTER_BYTES * layout.n_sampling
    if averaged:
        to_chip["weighting"] = REGISTER_BYTES * layout.n_averaging
    to_chip["control"] = REGISTER_BYTES * CONTROL_WRITES
    to_chip["inputs"] = 4 * layout.input_words(n)
    words = STREAM_BEAT_BYTES * layout.output_words(n, averaged)
    from_chip = {"u_star": words} if averaged else {"costs": words}
    return LinkBytes(to_chip, from_chip)
