#include "request.hpp"

#include <algorithm>
#include <vector>

namespace lidar::tools::simstage {
namespace {

// RTU frames end in a 2-byte CRC (header length 1: the unit id); TCP frames do not
// (header length 7: the MBAP header).
std::size_t trailer_length(int header_length) {
    return header_length == 1 ? 2 : 0;
}

std::uint16_t be16(std::span<const std::uint8_t> pdu, std::size_t at) {
    return static_cast<std::uint16_t>((pdu[at] << 8) | pdu[at + 1]);
}

}  // namespace

Request decode_request(std::span<const std::uint8_t> adu, int header_length) noexcept {
    Request r;
    const auto header = static_cast<std::size_t>(std::max(header_length, 0));
    if (adu.size() <= header) return r;
    const std::span<const std::uint8_t> pdu = adu.subspan(header);
    r.function = pdu[0];
    if (pdu.size() >= 3) r.address = be16(pdu, 1);
    // The frame must hold what its header claims before any register is touched: a short
    // frame, or a byte count that disagrees with the register count, is answered with
    // exception 03 (illegal data value) and changes nothing.
    const std::size_t trailer = trailer_length(header_length);
    const std::size_t pdu_bytes = pdu.size() >= trailer ? pdu.size() - trailer : 0;
    const int f = r.function;
    r.well_formed = pdu_bytes >= 5;
    if (r.well_formed && (f == 0x03 || f == 0x04 || f == 0x10)) r.count = be16(pdu, 3);
    if (r.well_formed && (f == 0x03 || f == 0x04)) r.well_formed = r.count >= 1 && r.count <= 125;
    if (r.well_formed && f == 0x10) {
        const auto claimed = static_cast<std::size_t>(2 * r.count);
        r.well_formed =
            r.count >= 1 && r.count <= 123 && pdu_bytes >= 6 + claimed && pdu[5] == claimed;
    }
    return r;
}

std::optional<int> answer_request(const Request& request, std::span<const std::uint8_t> adu,
                                  int header_length, Emulation& emulation,
                                  std::uint16_t* registers) {
    const int function = request.function;
    const std::uint16_t address = request.address;
    const int count = request.count;
    if (!emulation.supports_function(function)) return kIllegalFunction;
    if (!request.well_formed) return kIllegalDataValue;
    if (address + count > 0xFFFF || !emulation.valid(address, count)) return kIllegalDataAddress;
    if (function == 0x03) {
        emulation.refresh(registers);
        return std::nullopt;
    }
    // Only 06h and 10h are writes this server implements; a product that answered another
    // function would need its own decoding here, so refuse rather than guess its layout.
    if (function != 0x06 && function != 0x10) return kIllegalFunction;

    // well_formed guarantees the bytes read below are inside the frame.
    const std::span<const std::uint8_t> pdu = adu.subspan(static_cast<std::size_t>(header_length));
    // Apply the write, let the emulation act on it, and answer: the normal echo, or an
    // exception with the registers restored as they were.
    const std::vector<std::uint16_t> saved(registers + address, registers + address + count);
    if (function == 0x06) {
        registers[address] = be16(pdu, 3);
    } else {
        for (int k = 0; k < count; ++k)
            registers[address + k] = be16(pdu, static_cast<std::size_t>(6 + 2 * k));
    }
    if (auto exc = emulation.written(address, count, registers)) {
        std::copy(saved.begin(), saved.end(), registers + address);
        return exc;
    }
    return std::nullopt;
}

}  // namespace lidar::tools::simstage
