// Array driver: the rollout array's native host protocol (hw/rollout/array.py) in C++, one Verilated
// model, no Python per cycle. Built by sim/native_bridge.py (verilator --cc --exe --build --prefix
// Varray) once per array top; it does per batch what the cocotb bridge (sim/bridge_tb.py) does with
// the host always ready, with the same cycle accounting, so RTLEngine(driver="native") gives the same
// replies as RTLEngine(driver="cocotb") at the speed of the bare model.
//
// Signals are driven before a rising edge and sampled after the falling edge that follows it, as the
// cocotb bridge does at the falling edge. After reset (rst high for two cycles, then one cycle low)
// the driver serves requests on stdin until stdin ends or a quit request. All words little-endian.
//   request:  uint32 kind (1 = batch, 0 = quit)
//     batch:  uint32 n_writes, then n_writes x (uint32 address, uint32 data)   register writes, in order
//             uint32 n_beats, uint32 beat_words, then n_beats x beat_words uint32 (word j = bits
//             [32j, 32j + 32) of i_u.payload; each beat held until i_u.ready takes it)
//             uint64 cycle_limit                               cycles after start before giving up
//   reply:    uint32 status (0 = done, 1 = cycle limit reached), uint64 cycles (start = cycle 1, up to
//             and including the cycle done is seen), uint32 error (the error port), uint32 busy,
//             uint32 count, then count x uint64 o_cost payloads in arrival order (bits [0, 16): index,
//             [16, 48): the word)
// A short read or a beat wider than the payload port ends the driver with a message on stderr, status 2.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <type_traits>
#include <vector>

#include "Varray.h"
#include "verilated.h"

namespace {

[[noreturn]] void fail(const char* what, unsigned long long detail) {
    std::fprintf(stderr, "array_driver: %s (%llu)\n", what, detail);
    std::exit(2);
}

bool read_exact(void* data, size_t bytes, bool eof_ok = false) {
    size_t got = std::fread(data, 1, bytes, stdin);
    if (got == bytes) return true;
    if (got == 0 && eof_ok && std::feof(stdin)) return false;
    fail("short read on stdin, bytes", got);
}

template <typename T> T read_value() {
    T value;
    read_exact(&value, sizeof value);
    return value;
}

template <typename T> void write_value(T value) { std::fwrite(&value, sizeof value, 1, stdout); }

// One clock cycle: the inputs set now are taken at the rising edge; outputs are read after the fall.
void cycle(Varray& top) {
    top.clk = 1;
    top.eval();
    top.clk = 0;
    top.eval();
}

// i_u.payload from beat_words 32-bit words, whatever C++ type Verilator gave the port.
template <typename Port> void set_payload(Port& port, const uint32_t* words, uint32_t count) {
    if constexpr (std::is_integral_v<Port>) {
        if (count * 32 > 8 * sizeof(Port)) fail("beat wider than i_u.payload, words", count);
        uint64_t value = 0;
        for (uint32_t j = 0; j < count; ++j) value |= uint64_t(words[j]) << (32 * j);
        port = static_cast<Port>(value);
    } else {
        if (count > Port::Words) fail("beat wider than i_u.payload, words", count);
        for (uint32_t j = 0; j < Port::Words; ++j) port[j] = j < count ? words[j] : 0;
    }
}

void batch(Varray& top) {
    const uint32_t n_writes = read_value<uint32_t>();
    std::vector<uint32_t> writes(2 * size_t(n_writes));
    if (n_writes) read_exact(writes.data(), 4 * writes.size());
    const uint32_t n_beats = read_value<uint32_t>();
    const uint32_t beat_words = read_value<uint32_t>();
    std::vector<uint32_t> beats(size_t(n_beats) * beat_words);
    if (!beats.empty()) read_exact(beats.data(), 4 * beats.size());
    const uint64_t cycle_limit = read_value<uint64_t>();

    for (uint32_t k = 0; k < n_writes; ++k) {
        top.cfg_we = 1;
        top.cfg_addr = writes[2 * k];
        top.cfg_data = writes[2 * k + 1];
        cycle(top);
    }
    top.cfg_we = 0;
    for (uint32_t b = 0; b < n_beats; ++b) {
        top.i_u___05Fvalid = 1;
        set_payload(top.i_u___05Fpayload, &beats[size_t(b) * beat_words], beat_words);
        bool taken;
        do {
            taken = top.i_u___05Fready;    // ready as the next rising edge sees it
            cycle(top);
        } while (!taken);
    }
    top.i_u___05Fvalid = 0;
    top.start = 1;
    cycle(top);
    top.start = 0;
    top.o_cost___05Fready = 1;
    std::vector<uint64_t> words;
    uint64_t cycles = 1;
    uint32_t status = 0;
    while (!top.done) {
        if (cycles > cycle_limit) {
            status = 1;
            break;
        }
        if (top.o_cost___05Fvalid) words.push_back(uint64_t(top.o_cost___05Fpayload));
        cycle(top);
        ++cycles;
    }
    top.o_cost___05Fready = 0;
    write_value<uint32_t>(status);
    write_value<uint64_t>(cycles);
    write_value<uint32_t>(uint32_t(top.error));
    write_value<uint32_t>(uint32_t(top.busy));
    write_value<uint32_t>(uint32_t(words.size()));
    if (!words.empty()) std::fwrite(words.data(), 8, words.size(), stdout);
    std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
    auto context = std::make_unique<VerilatedContext>();
    context->commandArgs(argc, argv);
    auto top = std::make_unique<Varray>(context.get());
    top->cfg_we = top->start = top->i_u___05Fvalid = top->o_cost___05Fready = 0;
    top->rst = 1;
    top->clk = 0;
    top->eval();
    cycle(*top);
    cycle(*top);
    top->rst = 0;
    cycle(*top);
    uint32_t kind;
    while (read_exact(&kind, sizeof kind, true) && kind == 1) batch(*top);
    top->final();
    return 0;
}
