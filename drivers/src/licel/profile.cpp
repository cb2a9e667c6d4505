#include "licel/profile.hpp"

#include "licel/protocol.hpp"

namespace lidar::drivers::licel {

bool needs_high_word(const LicelSettings& s, unsigned adc_bits, unsigned pc_bits,
                     std::uint32_t shots) noexcept {
    return (s.analog && protocol::analog_needs_high_word(adc_bits, shots)) ||
           (s.photon_counting && protocol::photon_needs_high_word(pc_bits, shots));
}

Result<AcquiredProfile> profile_from_blocks(const LicelSettings& s, unsigned adc_bits,
                                            unsigned pc_bits, std::uint32_t shots,
                                            const DataBlocks& b, std::size_t& clipped) {
    AcquiredProfile p;
    p.shots = shots;
    clipped = 0;
    if (s.analog) {
        const bool analog_phm = protocol::analog_needs_high_word(adc_bits, shots);
        auto sums = protocol::combine_analog(
            b.lsw, b.msw,
            analog_phm ? std::span<const std::uint16_t>(b.phm) : std::span<const std::uint16_t>(),
            adc_bits);
        if (!sums) return sums.error();
        p.analog_mv.resize(sums.value().sums.size());
        for (std::size_t i = 0; i < p.analog_mv.size(); ++i) {
            p.analog_mv[i] =
                protocol::analog_mv(sums.value().sums[i], shots, s.input_range_mv, adc_bits);
        }
        clipped = sums.value().clipped_bins;
    }
    if (s.photon_counting) {
        const bool photon_phm = protocol::photon_needs_high_word(pc_bits, shots);
        auto counts =
            protocol::combine_photon(b.pho, photon_phm ? std::span<const std::uint16_t>(b.phm)
                                                       : std::span<const std::uint16_t>());
        if (!counts) return counts.error();
        p.photon_counts.assign(counts.value().begin(), counts.value().end());
    }
    p.bin_width_m = s.bin_width_m;
    p.first_bin_range_m = s.first_bin_range_m;
    p.wavelength_nm = s.wavelength_nm;
    return p;
}

}  // namespace lidar::drivers::licel
