"""The batch message an :class:`sim.engines.RTLEngine` sends its testbench, as the native ports see it.

Both testbenches of the native top (:mod:`sim.bridge_tb` under cocotb, :mod:`sim.native_bridge`'s C++
main) write the same registers in the same order: N, x0, p (the ``cfg_addr`` map of
:mod:`hw.rollout.regfile`), then the message's further ``writes`` (sampling and averaging words).
"""

__all__ = ["register_writes"]


def register_writes(msg):
    """``[(cfg_addr, uint32), ...]`` of a batch message: N at ``n_addr``, x0 from 0, p after x0, then ``writes``."""
    n_x = len(msg["x0"])
    return ([(msg["n_addr"], msg["n"])] + list(enumerate(msg["x0"]))
            + [(n_x + k, v) for k, v in enumerate(msg["p"])] + [tuple(w) for w in msg.get("writes", [])])
