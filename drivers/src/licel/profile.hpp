#pragma once
// The data blocks of one Licel acquisition (from DATA? or from a push frame) as the profile
// the rest of the project uses: photon counts summed over the shots, analog mean mV per
// shot (protocol.hpp, subsec. 5.2 and 5.3). Pure functions; used by LicelDigitizer and
// LicelPushStream.
#include <cstdint>
#include <lidar/drivers/digitizer.hpp>
#include <lidar/drivers/licel/digitizer.hpp>
#include <lidar/drivers/result.hpp>
#include <vector>

namespace lidar::drivers::licel {

// Valid words only (word 0 dropped). Empty blocks for the channels not read; `phm` empty
// when the sums do not need their high bits.
struct DataBlocks {
    std::vector<std::uint16_t> lsw, msw, phm, pho;
};

// Which blocks the sums of `shots` shots need with these settings and bit widths.
[[nodiscard]] bool needs_high_word(const LicelSettings& s, unsigned adc_bits, unsigned pc_bits,
                                   std::uint32_t shots) noexcept;

// errc::protocol when blocks differ in length. `clipped` receives the analog bins whose
// clip flag is set. The profile's times and source are left for the caller.
[[nodiscard]] Result<AcquiredProfile> profile_from_blocks(const LicelSettings& s, unsigned adc_bits,
                                                          unsigned pc_bits, std::uint32_t shots,
                                                          const DataBlocks& blocks,
                                                          std::size_t& clipped);

}  // namespace lidar::drivers::licel
