// Soak driver: streams operand pairs through one Verilated float32 core, one pair per clock, with no
// Python in the loop. Built by sim/soak.py (verilator --cc --exe --build --prefix Vsoak) once per
// (op, latency); FP_LATENCY (cycles, a -D flag) says whether the core has a clock (latency > 0) or is
// combinational (latency 0: no clk/rst ports).
//
// Protocol on stdin/stdout, all little-endian, repeated until stdin ends:
//   in:  uint64 n, then n uint32 a[i], then n uint32 b[i]   (binary32 bit patterns)
//   out: n uint32 z[i]                                       (result bits, or 0/1 for comparisons)
// Each chunk is fed on consecutive cycles with i_valid high, then the pipeline drains with i_valid low.
// A result must appear on o_valid exactly FP_LATENCY cycles after its operands went in; anything else
// (a missing, early or late result, a short read) is reported on stderr and ends the driver with status 2.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

#include "Vsoak.h"
#include "verilated.h"

#ifndef FP_LATENCY
#error "FP_LATENCY (the core's latency in cycles) must be defined"
#endif

namespace {

[[noreturn]] void fail(const char* what, unsigned long long detail) {
    std::fprintf(stderr, "soak_driver: %s (%llu)\n", what, detail);
    std::exit(2);
}

bool read_exact(void* data, size_t bytes, bool eof_ok) {
    size_t got = std::fread(data, 1, bytes, stdin);
    if (got == bytes) return true;
    if (got == 0 && eof_ok && std::feof(stdin)) return false;
    fail("short read on stdin, bytes", got);
}

#if FP_LATENCY > 0
// One clock cycle: inputs already set; sample the registered outputs, then the rising edge.
inline void half_low(Vsoak& core) {
    core.clk = 0;
    core.eval();
}
inline void rising(Vsoak& core) {
    core.clk = 1;
    core.eval();
}
#endif

// Stream n pairs through the core; results into z. Cycle c feeds pair c (c < n); the result of pair k
// is read in cycle k + FP_LATENCY, before that cycle's rising edge (latency 0: after the inputs settle).
void run_chunk(Vsoak& core, const uint32_t* a, const uint32_t* b, uint32_t* z, uint64_t n) {
    uint64_t got = 0;
    for (uint64_t cycle = 0; got < n; ++cycle) {
        if (cycle < n) {
            core.a = a[cycle];
            core.b = b[cycle];
            core.i_valid = 1;
        } else {
            core.i_valid = 0;
        }
#if FP_LATENCY > 0
        half_low(core);
#else
        core.eval();
#endif
        if (core.o_valid) {
            if (cycle != got + FP_LATENCY) fail("result at the wrong cycle, cycle", cycle);
            z[got++] = static_cast<uint32_t>(core.z);
        } else if (cycle >= got + FP_LATENCY && cycle < n + FP_LATENCY) {
            fail("no result when one was due, cycle", cycle);
        }
#if FP_LATENCY > 0
        rising(core);
#endif
    }
}

}  // namespace

int main(int argc, char** argv) {
    auto context = std::make_unique<VerilatedContext>();
    context->commandArgs(argc, argv);
    Vsoak core{context.get()};
    core.a = 0;
    core.b = 0;
    core.i_valid = 0;
#if FP_LATENCY > 0
    core.rst = 1;
    for (int i = 0; i < 2; ++i) {
        half_low(core);
        rising(core);
    }
    core.rst = 0;
#endif
    core.eval();
    std::vector<uint32_t> a, b, z;
    uint64_t n = 0;
    while (read_exact(&n, sizeof n, true)) {
        if (n > (uint64_t{1} << 30)) fail("chunk too large, pairs", n);
        a.resize(n);
        b.resize(n);
        z.resize(n);
        read_exact(a.data(), n * sizeof(uint32_t), false);
        read_exact(b.data(), n * sizeof(uint32_t), false);
        run_chunk(core, a.data(), b.data(), z.data(), n);
        if (std::fwrite(z.data(), sizeof(uint32_t), n, stdout) != n) fail("short write on stdout, pairs", n);
        std::fflush(stdout);
    }
    core.final();
    return 0;
}
