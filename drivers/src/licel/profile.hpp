#pragma once
// The data blocks of one Licel acquisition (from DATA? or from a push frame) as the profile
// the rest of the project uses: per channel, photon counts summed over the shots or the
// analog mean mV per shot (protocol.hpp, subsec. 5.2 and 5.3). Pure functions; used by
// LicelDigitizer's acquisitions and its push mode.
#include <cstdint>
#include <lidar/drivers/digitizer.hpp>
#include <lidar/drivers/licel/digitizer.hpp>
#include <lidar/drivers/result.hpp>
#include <span>
#include <vector>

#include "licel/protocol.hpp"

namespace lidar::drivers::licel {

// The bit widths TRTYPE? reported for a recorder.
struct RecorderBits {
    unsigned adc_bits = 12;
    unsigned pc_bits = 4;
};

// The recorders the channels use, ascending, each once.
[[nodiscard]] std::vector<unsigned> recorders_of(const std::vector<LicelChannel>& channels);

// The datasets a channel is read from, in reading order: LSW, MSW (analog) or PC (photon
// counting), then PHM when the sums of `shots` shots need their high bits. Choice: each
// channel reads the PHM block it needs, even when the analog and the photon-counting
// channel of one recorder memory could share it (one more block of 2 (bins + 1) bytes).
[[nodiscard]] std::vector<protocol::Dataset> channel_datasets(const LicelChannel& c,
                                                              RecorderBits bits,
                                                              std::uint32_t shots);

// `blocks` in the order of channel_datasets(), valid words only (word 0 dropped).
// errc::protocol when blocks differ in length. `clipped` receives the analog bins whose
// clip flag is set.
[[nodiscard]] Result<ChannelProfile> channel_from_blocks(
    const LicelChannel& c, RecorderBits bits, std::uint32_t shots,
    std::span<const std::vector<std::uint16_t>> blocks, std::size_t& clipped);

// The single-channel views of a profile: photon_counts and analog_mv from the first channel
// of each kind, shots from the first channel.
void set_first_channel_views(AcquiredProfile& p);

}  // namespace lidar::drivers::licel
