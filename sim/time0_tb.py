"""cocotb bench of ``tests/test_runner.py``: the value of ``dut.y`` 1 ns into the simulation, as the
simulator shows it (``x`` bits included), written to ``$TIME0_RESULT``."""

import os

import cocotb
from cocotb.triggers import Timer


@cocotb.test()
async def read_at_time_zero(dut):
    dut.clk.value = 0
    dut.rst.value = 0
    await Timer(1, unit="ns")
    with open(os.environ["TIME0_RESULT"], "w") as out:
        out.write(str(dut.y.value))
