#pragma once
// How lidar-sim-stage reads one Modbus request and what it answers, apart from the link:
// libmodbus receives the frame and sends the answer (main.cpp), these functions decide.
// Kept free of libmodbus so that the fuzz tests (tests/fuzz) run the decoding on any bytes.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include "emulation.hpp"

namespace lidar::tools::simstage {

// The request's header fields, as far as the frame holds them.
struct Request {
    int function = 0;           // 0 when the frame holds no PDU at all
    std::uint16_t address = 0;  // first register; 0 when the frame is too short for it
    int count = 1;              // registers read or written (1 for 06h)
    // The frame holds what its header claims: a complete address and count, a count in
    // the function's range and, for 10h, a byte count that matches the registers.
    bool well_formed = false;
};

// Modbus exception codes (Modbus Application Protocol V1.1b3, section 7).
inline constexpr int kIllegalFunction = 0x01;
inline constexpr int kIllegalDataAddress = 0x02;
inline constexpr int kIllegalDataValue = 0x03;

// adu: the whole frame as modbus_receive() returned it. header_length: what
// modbus_get_header_length() says, 1 for RTU (whose frames end in a 2-byte CRC) and 7 for
// TCP. Reads nothing outside adu; never throws.
Request decode_request(std::span<const std::uint8_t> adu, int header_length) noexcept;

// Answers a decoded request against the emulation: the exception code to send, or
// std::nullopt for the normal answer (modbus_reply, which then reads the registers). A
// read refreshes the registers first; a write is stored, handed to the emulation, and
// undone when the emulation refuses it. registers: the whole image, 0xFFFF registers.
std::optional<int> answer_request(const Request& request, std::span<const std::uint8_t> adu,
                                  int header_length, Emulation& emulation,
                                  std::uint16_t* registers);

}  // namespace lidar::tools::simstage
