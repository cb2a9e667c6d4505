#include "licel/profile.hpp"

#include <algorithm>

namespace lidar::drivers::licel {

std::vector<unsigned> recorders_of(const std::vector<LicelChannel>& channels) {
    std::vector<unsigned> out;
    for (const auto& c : channels) out.push_back(c.recorder);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

std::vector<protocol::Dataset> channel_datasets(const LicelChannel& c, RecorderBits bits,
                                                std::uint32_t shots) {
    using D = protocol::Dataset;
    std::vector<D> out;
    if (c.photon_counting) {
        out.push_back(D::photon);
        if (protocol::photon_needs_high_word(bits.pc_bits, shots)) out.push_back(D::high_word);
    } else {
        out.push_back(D::analog_lsw);
        out.push_back(D::analog_msw);
        if (protocol::analog_needs_high_word(bits.adc_bits, shots)) out.push_back(D::high_word);
    }
    return out;
}

Result<ChannelProfile> channel_from_blocks(const LicelChannel& c, RecorderBits bits,
                                           std::uint32_t shots,
                                           std::span<const std::vector<std::uint16_t>> blocks,
                                           std::size_t& clipped) {
    const std::size_t want = channel_datasets(c, bits, shots).size();
    if (blocks.size() != want) {
        return make_error(errc::protocol, "channel " + c.name + ": " +
                                              std::to_string(blocks.size()) + " data blocks for " +
                                              std::to_string(want));
    }
    ChannelProfile p;
    p.name = c.name;
    p.recorder = c.recorder;
    p.memory = c.memory;
    p.photon_counting = c.photon_counting;
    p.wavelength_nm = c.wavelength_nm;
    p.polarisation = c.polarisation;
    p.pmt_voltage_v = c.pmt_voltage_v;
    p.discriminator = c.photon_counting ? c.discriminator : -1;
    p.input_range_mv = c.photon_counting ? 0.0 : c.input_range_mv;
    p.adc_bits = c.photon_counting ? 0 : bits.adc_bits;
    p.shots = shots;
    clipped = 0;
    const std::span<const std::uint16_t> none;
    if (c.photon_counting) {
        auto counts = protocol::combine_photon(blocks[0], want > 1 ? std::span(blocks[1]) : none);
        if (!counts) return counts.error();
        p.values.assign(counts.value().begin(), counts.value().end());
    } else {
        auto sums = protocol::combine_analog(blocks[0], blocks[1],
                                             want > 2 ? std::span(blocks[2]) : none, bits.adc_bits);
        if (!sums) return sums.error();
        p.values.resize(sums.value().sums.size());
        for (std::size_t i = 0; i < p.values.size(); ++i) {
            p.values[i] =
                protocol::analog_mv(sums.value().sums[i], shots, c.input_range_mv, bits.adc_bits);
        }
        clipped = sums.value().clipped_bins;
    }
    return p;
}

void set_first_channel_views(AcquiredProfile& p) {
    bool photon = false;
    bool analog = false;
    for (const auto& c : p.channels) {
        if (c.photon_counting && !photon) {
            p.photon_counts = c.values;
            photon = true;
        }
        if (!c.photon_counting && !analog) {
            p.analog_mv = c.values;
            analog = true;
        }
    }
    if (!p.channels.empty()) p.shots = p.channels.front().shots;
}

}  // namespace lidar::drivers::licel
