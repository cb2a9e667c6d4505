#pragma once
// The Licel Ethernet controller's command protocol: command text, reply parsing and the
// binary data words. Pure functions, no I/O; used by the driver (client side) and by
// lidar-sim-licel (server side), so both ends agree by construction.
//
// References. Licel GmbH, "Ethernet Controller - Programming manual"
// (licel.com/manuals/ethernet_pmt_tr.pdf), sec. 9.1 "Command list" (anchors TCPIP.SELECT,
// TCPIP.CLEAR, TCPIP.START, TCPIP.STOP, TCPIP.STAT, TCPIP.TRTYPE, TCPIP.SETMAXSHOTS,
// TCPIP.DATA), and Licel GmbH, "Programming manual" (licel.com/manuals/programmingManual.pdf)
// subsec. 5.2 (combining the raw data sets) and 5.3 (normalisation and scaling). Where the
// details below go beyond what those sections state, they follow the controller's
// behaviour as Licel's own published TCP/IP client libraries (C and Python) rely on it;
// the remaining choices are marked "Choice:".
//
// Framing (sec. 9.1): commands are ASCII lines terminated by CR LF, sent to the command
// port (default 2055); Licel's library ends a reply line at CR LF, LF or CR alike. Every command
// except DATA? is answered by one short ASCII line terminated by CR LF ("START executed", "CLEAR
// Memory executed", "Shots 1234 Armed", ...). DATA? is answered by exactly 2 * n bytes of binary
// data and nothing else (no CR LF).
//
// Data words (subsec. 5.2): 16-bit unsigned words, least significant byte first (the
// controller's native order; Licel's clients read them as host-order uint16 on x86).
// The first word of every block is not valid "due to the data transmission scheme":
// clients request bins + 1 words and drop word 0.
// - Analog, 12-bit recorders: sum = LSW + ((MSW & 0x00FF) << 16), a 24-bit sum of the ADC
//   codes over the shots; MSW bit 8 (0x0100) is the clip flag (the input was over range
//   at least once in this bin).
// - Analog, 16-bit recorders: sum = LSW + ((MSW & 0x0FFF) << 16) + ((MSW & 0xE000) << 15)
//   [+ ((PHM & 0x0100) << 23) when more than 4096 shots were summed]; MSW bit 12 (0x1000)
//   is the clip flag.
// - Photon counting: the PHO word & 0x7FFF is the count sum (bit 15 carries the overflow
//   flag), unless the shots exceed what the counter width allows (PC bits 4: 4096 shots,
//   6: 1024, 8: 256); then the count is PHO (all 16 bits) + ((PHM & 0x00FF) << 16).
// Scaling (subsec. 5.3): analog mean per shot in mV = sum / shots * range_mV / 2^bits;
// photon count rate in MHz = counts / shots * (150 m / bin width in m) (150 m is the range
// that light covers in 1 us, halved for the two-way path).
//
// Threads: every function is reentrant. Errors: parsers return Result (errc::protocol for
// malformed text, licel_errc for refusals); encoders do not throw.
#include <cstdint>
#include <lidar/drivers/licel/error.hpp>
#include <lidar/drivers/result.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::drivers::licel::protocol {

inline constexpr std::uint16_t kDefaultPort = 2055;
inline constexpr std::string_view kTerminator = "\r\n";
// Choice: the longest reply line accepted, terminator included (real replies are < 200).
inline constexpr std::size_t kMaxReplyBytes = 1024;
// SETMAXSHOTS accepts 2 .. 65534 shots (sec. 9.1, TCPIP.SETMAXSHOTS).
inline constexpr std::uint32_t kMinShots = 2;
inline constexpr std::uint32_t kMaxShots = 65534;
// The longest trace a recorder holds (SETMAXBINS allows up to 32768).
inline constexpr std::uint32_t kMaxBins = 32768;

enum class Dataset : std::uint8_t {
    photon,      // "PC" (Licel's current Python library; its C library and older manuals
                 // spell it "PHO": the server accepts both)
    analog_lsw,  // "LSW"
    analog_msw,  // "MSW"
    high_word,   // "PHM": photon bits 16..23, analog bit 31 (16-bit recorders)
    // Squared data (recorders with HWCAP bit 0x20): per bin, the sum over the shots of the
    // square of each shot's value, for the standard error of the mean.
    analog_sq_low,   // "A2L": bits 0..15
    analog_sq_mid,   // "A2M": bits 16..31
    analog_sq_high,  // "A2H": bits 32..47
    photon_sq_low,   // "P2L": bits 0..15
    photon_sq_high,  // "P2M": bits 16..31
};
[[nodiscard]] std::string_view dataset_name(Dataset d) noexcept;
[[nodiscard]] std::optional<Dataset> parse_dataset(std::string_view name) noexcept;
// Memories A and B are the recorder's two acquisition memories; C and D exist on recorders
// with the extra shot counters (HWCAP 0x02, 0x04). 'A'..'D'.
[[nodiscard]] bool valid_memory(char memory) noexcept;

// --- Commands (each with its CR LF) -------------------------------------------------
// Identification ("*IDN?": free text with at least one space) and the controller's
// capabilities ("CAP?": "CAP" and a list of installed module kinds, "TR" for transient
// recorders; Licel's library checks for "CAP" only).
[[nodiscard]] std::string idn_command();
[[nodiscard]] std::string capabilities_command();
// SELECT <n>, SELECT a,b,c (several recorders for the M... commands and MPUSH), SELECT -1
// (none). The controller answers "executed" for any number 0..15, installed or not: STAT?
// afterwards tells (Licel's library lists the recorders that way).
[[nodiscard]] std::string select_command(unsigned recorder);
[[nodiscard]] std::string select_command(std::span<const unsigned> recorders);
[[nodiscard]] std::string select_none_command();
[[nodiscard]] std::string clear_command();
[[nodiscard]] std::string start_command();
[[nodiscard]] std::string stop_command();
// CONTINUE: acquire further shots on top of the memory's sums (START clears them first).
[[nodiscard]] std::string continue_command();
// The same for every selected recorder.
[[nodiscard]] std::string multi_clear_command();
[[nodiscard]] std::string multi_start_command();
[[nodiscard]] std::string multi_stop_command();
[[nodiscard]] std::string multi_continue_command();
// SLAVE: back to the controller's idle (slave) mode; ends push mode.
[[nodiscard]] std::string slave_command();
[[nodiscard]] std::string status_command();
[[nodiscard]] std::string trtype_command();
[[nodiscard]] std::string set_max_shots_command(std::uint32_t shots);
// LIMIT 4K / LIMIT 64K: the older recorders' shot limit (newer ones take SETMAXSHOTS).
[[nodiscard]] std::string shot_limit_command(bool limit_64k);
// The analog input ranges of Licel recorders: RANGE 0 (-500 mV), 1 (-100 mV), 2 (-20 mV).
// nullopt for any other range.
[[nodiscard]] std::optional<std::string> range_command(double input_range_mv);
// THRESHOLD 1 / 0: the discriminator's high (damped) or low threshold range.
[[nodiscard]] std::string threshold_command(bool high_range);
// DISC <level>, level 0..63 (the discriminator's 6-bit setting).
inline constexpr unsigned kMaxDiscriminator = 63;
[[nodiscard]] std::string discriminator_command(unsigned level);
// DATA? <device> <words> <PC|LSW|MSW|PHM|A2L|A2M|A2H|P2L|P2M> <A|B|C|D>
[[nodiscard]] std::string data_command(unsigned recorder, std::uint32_t words, Dataset dataset,
                                       char memory);

// --- Push mode ------------------------------------------------------------------------
// "MPUSH <shots> <dev> <words> <dataset> <memory> [<dev> <words> <dataset> <memory>]...":
// the controller acquires <shots> shots over and over on the recorders named, and after
// each acquisition sends one frame with every dataset listed, in that order, on the push
// port (the command port + 1), until SLAVE. Licel's library pads the device number to two
// characters, so fields are separated by runs of spaces. Each dataset carries `words`
// words, the first of which is not valid (as in DATA?).
inline constexpr std::uint16_t kPushPortOffset = 1;
// Choice: at most 32 datasets per MPUSH (4 memories x 2 channels x 4 recorders).
inline constexpr std::size_t kMaxPushDatasets = 32;
struct PushDataset {
    unsigned recorder = 0;
    std::uint32_t words = 0;
    Dataset dataset = Dataset::photon;
    char memory = 'A';
    friend bool operator==(const PushDataset&, const PushDataset&) = default;
};
struct PushRequest {
    std::uint32_t shots = 0;
    std::vector<PushDataset> datasets;
};
[[nodiscard]] std::string mpush_command(const PushRequest& request);
// Server side: the request, or errc::protocol naming what is wrong.
[[nodiscard]] Result<PushRequest> parse_mpush_command(std::string_view line);
// One frame: 0xFF 0xFF, a 32-bit timestamp (milliseconds, little-endian; Licel's library
// reads it big-endian from ColdFire-based controllers, whose *IDN? names them), then per
// dataset a 16-bit shot word and its `words` data words, all little-endian. Choice: the
// shot word is the shots acquired plus 2 (Licel's library writes the word minus 2 into its
// files: the recorder's two clearing cycles); push_shots() undoes it.
struct PushFrame {
    std::uint32_t timestamp_ms = 0;
    std::vector<std::uint16_t> shot_words;
    std::vector<std::vector<std::uint16_t>> blocks;
};
[[nodiscard]] std::size_t push_frame_bytes(std::span<const PushDataset> layout) noexcept;
[[nodiscard]] std::uint32_t push_shots(std::uint16_t shot_word) noexcept;
[[nodiscard]] std::uint16_t push_shot_word(std::uint32_t shots) noexcept;
void append_push_frame(const PushFrame& frame, std::vector<std::uint8_t>& out);
// `bytes` must be exactly push_frame_bytes(layout) long and start with 0xFF 0xFF; else
// errc::protocol naming the offset.
[[nodiscard]] Result<PushFrame> parse_push_frame(std::span<const std::uint8_t> bytes,
                                                 std::span<const PushDataset> layout);

// --- Replies --------------------------------------------------------------------------
// A reply line without its CR LF: printable ASCII only, else errc::protocol.
[[nodiscard]] Status check_reply_text(std::string_view line);
// Replies to SELECT, CLEAR, START, STOP, CONTINUE, SETMAXSHOTS, LIMIT, SLAVE, MPUSH and
// the M... commands: ok when the line says "executed" anywhere (real controllers append
// undocumented text to some replies); licel_errc::unknown_command / no_such_recorder /
// command_failed for the controller's refusals; errc::protocol for text that is not a
// reply at all. `command` (without CR LF) names the request in the message.
[[nodiscard]] Status expect_executed(std::string_view reply, std::string_view command);
// The same test with another phrase: RANGE answers "... set to -100mV", THRESHOLD "...
// Damping ...", DISC "... set to ...", *IDN? any text with a space, CAP? "CAP ...".
[[nodiscard]] Status expect_reply(std::string_view reply, std::string_view command,
                                  std::string_view phrase);
// The phrase RANGE's reply must hold for a range: "set to -100mV".
[[nodiscard]] std::string range_reply_phrase(double input_range_mv);
// CAP?: the words after "CAP" ("TR", "PMT", "APD", ...).
[[nodiscard]] Result<std::vector<std::string>> parse_capabilities(std::string_view reply);

// STAT?: "Shots <n>[ Armed][ MemB]". Armed: the recorder is still acquiring.
struct RecorderStatus {
    std::uint32_t shots = 0;
    bool armed = false;
    bool memory_b = false;
};
[[nodiscard]] Result<RecorderStatus> parse_status(std::string_view reply);
[[nodiscard]] std::string format_status(const RecorderStatus& status);  // with CR LF

// TRTYPE?: "TRTYPE ADC Bits <a> PC Bits <p> FIFOLength <n> binwidth <w> ID <id> HWCAP <h>
// binshift <s>". Choice: the unit of "binwidth" is not settled by the public record (Licel's
// Python client defaults it to 7.5, i.e. metres at 20 MHz; its C client names it a sampling
// rate with default 20.0); the driver only reports it and takes the bin width from its
// settings.
struct RecorderType {
    unsigned adc_bits = 12;
    unsigned pc_bits = 4;
    std::uint32_t fifo_length = 16384;
    double bin_width = 7.5;
    std::string id = "0";
    std::string hwcap = "0x00";
    double bin_shift = 0.0;
};
[[nodiscard]] Result<RecorderType> parse_trtype(std::string_view reply);
[[nodiscard]] std::string format_trtype(const RecorderType& type);  // with CR LF

// --- Data words -----------------------------------------------------------------------
// Little-endian 16-bit words; bytes.size() must be even (else errc::protocol).
[[nodiscard]] Result<std::vector<std::uint16_t>> decode_words(std::span<const std::uint8_t> bytes);
void append_words(std::span<const std::uint16_t> words, std::vector<std::uint8_t>& out);

// Whether the PHM block is needed to hold the sums of `shots` shots.
[[nodiscard]] bool analog_needs_high_word(unsigned adc_bits, std::uint32_t shots) noexcept;
[[nodiscard]] bool photon_needs_high_word(unsigned pc_bits, std::uint32_t shots) noexcept;
// The largest analog sum the words can carry: 2^24 - 1 (12-bit), 2^32 - 1 (16-bit).
[[nodiscard]] std::uint64_t max_analog_sum(unsigned adc_bits) noexcept;

struct AnalogSums {
    std::vector<std::uint64_t> sums;  // ADC codes summed over the shots
    std::size_t clipped_bins = 0;     // bins whose clip flag is set
};
// Valid words only (the leading invalid word already dropped). `phm` may be empty (then
// treated as zero). adc_bits is 12 or 16 (anything but 16 uses the 12-bit layout).
// errc::protocol when the blocks differ in length.
[[nodiscard]] Result<AnalogSums> combine_analog(std::span<const std::uint16_t> lsw,
                                                std::span<const std::uint16_t> msw,
                                                std::span<const std::uint16_t> phm,
                                                unsigned adc_bits);
// The inverse, for the server (clipped[i] != 0: the clip flag of bin i): sums above
// max_analog_sum() saturate and set the clip flag
// (Choice: the controller's behaviour on a sum overflow is not documented).
void split_analog(std::span<const std::uint64_t> sums, std::span<const std::uint8_t> clipped,
                  unsigned adc_bits, std::vector<std::uint16_t>& lsw,
                  std::vector<std::uint16_t>& msw, std::vector<std::uint16_t>& phm);

// Squared data: analog A2L + (A2M << 16) + (A2H << 32); photon P2L + (P2M << 16) (Choice:
// the words are combined by their names, low word first; Licel's Python reader swaps the
// two photon words). `words_low_first` holds the blocks, lowest first, all of one length;
// errc::protocol when they differ.
[[nodiscard]] Result<std::vector<std::uint64_t>> combine_squared(
    std::span<const std::vector<std::uint16_t>> words_low_first);
// The inverse: `parts` blocks (3 analog, 2 photon), each value saturating at 2^(16 parts)-1.
void split_squared(std::span<const std::uint64_t> squares, unsigned parts,
                   std::vector<std::vector<std::uint16_t>>& out);
// The standard error of the per-shot mean from the sum and the sum of squares over `shots`
// shots, in the units of the values: sqrt((sq - sum^2 / n) / (n (n - 1))); 0 for n < 2 or a
// negative variance (rounding in the recorder).
[[nodiscard]] double standard_error(double sum, double sum_of_squares,
                                    std::uint32_t shots) noexcept;

// Photon count sums; `phm` empty unless photon_needs_high_word().
[[nodiscard]] Result<std::vector<std::uint32_t>> combine_photon(std::span<const std::uint16_t> pho,
                                                                std::span<const std::uint16_t> phm);
// The inverse; counts saturate at 0x7FFF (flag bit 15 set) without the high word and at
// 2^24 - 1 with it. `phm` receives the photon high bytes (OR them into the analog PHM).
void split_photon(std::span<const std::uint32_t> counts, bool use_high_word,
                  std::vector<std::uint16_t>& pho, std::vector<std::uint16_t>& phm);

// Subsec. 5.3 conversions. shots >= 1 (0 is treated as 1, as Licel's clients do).
[[nodiscard]] double analog_mv(std::uint64_t sum, std::uint32_t shots, double input_range_mv,
                               unsigned adc_bits) noexcept;
[[nodiscard]] double photon_rate_mhz(double counts, std::uint32_t shots,
                                     double bin_width_m) noexcept;

}  // namespace lidar::drivers::licel::protocol
