#include "licel/protocol.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>

namespace lidar::drivers::licel::protocol {
namespace {

std::string line(std::string text) {
    text += kTerminator;
    return text;
}

std::vector<std::string_view> split_words(std::string_view s) {
    std::vector<std::string_view> out;
    std::size_t i = 0;
    while (i < s.size()) {
        while (i < s.size() && s[i] == ' ') ++i;
        const std::size_t start = i;
        while (i < s.size() && s[i] != ' ') ++i;
        if (i > start) out.push_back(s.substr(start, i - start));
    }
    return out;
}

template <class T>
bool parse_unsigned(std::string_view s, T& out) {
    if (s.empty()) return false;
    const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
    return ec == std::errc{} && ptr == s.data() + s.size();
}

bool parse_double(std::string_view s, double& out) {
    if (s.empty()) return false;
    const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
    return ec == std::errc{} && ptr == s.data() + s.size() && std::isfinite(out);
}

std::string quoted(std::string_view s) {
    std::string out = "\"";
    out.append(s.substr(0, 80));
    if (s.size() > 80) out += "...";
    out += '"';
    return out;
}

Error protocol_error(std::string what, std::string_view reply) {
    return make_error(errc::protocol, std::move(what) + ": " + quoted(reply));
}

bool contains(std::string_view s, std::string_view what) {
    return s.find(what) != std::string_view::npos;
}

}  // namespace

namespace {
struct DatasetName {
    Dataset dataset;
    std::string_view name;
};
constexpr DatasetName kDatasetNames[] = {
    {Dataset::photon, "PC"},          {Dataset::analog_lsw, "LSW"},
    {Dataset::analog_msw, "MSW"},     {Dataset::high_word, "PHM"},
    {Dataset::analog_sq_low, "A2L"},  {Dataset::analog_sq_mid, "A2M"},
    {Dataset::analog_sq_high, "A2H"}, {Dataset::photon_sq_low, "P2L"},
    {Dataset::photon_sq_high, "P2M"},
};
}  // namespace

std::string_view dataset_name(Dataset d) noexcept {
    for (const auto& n : kDatasetNames)
        if (n.dataset == d) return n.name;
    return "PC";
}

std::optional<Dataset> parse_dataset(std::string_view name) noexcept {
    if (name == "PHO") return Dataset::photon;
    for (const auto& n : kDatasetNames)
        if (n.name == name) return n.dataset;
    return std::nullopt;
}

bool valid_memory(char memory) noexcept {
    return memory >= 'A' && memory <= 'D';
}

std::string idn_command() {
    return line("*IDN?");
}
std::string capabilities_command() {
    return line("CAP?");
}
std::string select_command(unsigned recorder) {
    return line("SELECT " + std::to_string(recorder));
}
std::string select_command(std::span<const unsigned> recorders) {
    std::string s = "SELECT ";
    for (std::size_t i = 0; i < recorders.size(); ++i) {
        if (i > 0) s += ',';
        s += std::to_string(recorders[i]);
    }
    return line(std::move(s));
}
std::string select_none_command() {
    return line("SELECT -1");
}
std::string clear_command() {
    return line("CLEAR");
}
std::string continue_command() {
    return line("CONTINUE");
}
std::string multi_clear_command() {
    return line("MCLEAR");
}
std::string multi_start_command() {
    return line("MSTART");
}
std::string multi_stop_command() {
    return line("MSTOP");
}
std::string multi_continue_command() {
    return line("MCONTINUE");
}
std::string slave_command() {
    return line("SLAVE");
}
std::string shot_limit_command(bool limit_64k) {
    return line(limit_64k ? "LIMIT 64K" : "LIMIT 4K");
}
std::optional<std::string> range_command(double input_range_mv) {
    if (input_range_mv == 500.0) return line("RANGE 0");
    if (input_range_mv == 100.0) return line("RANGE 1");
    if (input_range_mv == 20.0) return line("RANGE 2");
    return std::nullopt;
}
std::string range_reply_phrase(double input_range_mv) {
    return "set to -" + std::to_string(static_cast<int>(input_range_mv)) + "mV";
}
std::string threshold_command(bool high_range) {
    return line(high_range ? "THRESHOLD 1" : "THRESHOLD 0");
}
std::string discriminator_command(unsigned level) {
    return line("DISC " + std::to_string(level));
}
std::string start_command() {
    return line("START");
}
std::string stop_command() {
    return line("STOP");
}
std::string status_command() {
    return line("STAT?");
}
std::string trtype_command() {
    return line("TRTYPE?");
}
std::string set_max_shots_command(std::uint32_t shots) {
    return line("SETMAXSHOTS " + std::to_string(shots));
}
std::string data_command(unsigned recorder, std::uint32_t words, Dataset dataset, char memory) {
    std::string s = "DATA? " + std::to_string(recorder) + " " + std::to_string(words) + " ";
    s += dataset_name(dataset);
    s += ' ';
    s += memory;
    return line(std::move(s));
}

Status check_reply_text(std::string_view reply) {
    for (const char c : reply) {
        const auto u = static_cast<unsigned char>(c);
        if (u < 0x20 || u > 0x7E) return protocol_error("reply is not printable ASCII", reply);
    }
    return {};
}

Status expect_executed(std::string_view reply, std::string_view command) {
    return expect_reply(reply, command, "executed");
}

Status expect_reply(std::string_view reply, std::string_view command, std::string_view phrase) {
    if (auto s = check_reply_text(reply); !s) return s;
    const std::string context = "'" + std::string(command) + "' answered " + quoted(reply);
    if (contains(reply, "unknown command")) return make_error(licel_errc::unknown_command, context);
    if (contains(reply, "not supported")) return make_error(licel_errc::no_such_recorder, context);
    if (contains(reply, phrase)) return {};
    if (contains(reply, "failed") || contains(reply, "Illegal") ||
        contains(reply, "out of range")) {
        return make_error(licel_errc::command_failed, context);
    }
    if (reply.empty()) return make_error(errc::protocol, context);
    return make_error(licel_errc::unexpected_reply,
                      context + " (expected '" + std::string(phrase) + "')");
}

Result<std::vector<std::string>> parse_capabilities(std::string_view reply) {
    if (auto s = expect_reply(reply, "CAP?", "CAP"); !s) return s.error();
    const auto words = split_words(reply);
    std::vector<std::string> out;
    bool after = false;
    for (const auto w : words) {
        if (after) out.emplace_back(w);
        if (w == "CAP") after = true;
    }
    return out;
}

Result<RecorderStatus> parse_status(std::string_view reply) {
    if (auto s = check_reply_text(reply); !s) return s.error();
    const auto words = split_words(reply);
    if (words.empty() || words[0] != "Shots") {
        if (contains(reply, "failed") || contains(reply, "unknown command")) {
            return make_error(licel_errc::command_failed, "'STAT?' answered " + quoted(reply));
        }
        return protocol_error("STAT? reply does not start with 'Shots'", reply);
    }
    RecorderStatus st;
    if (words.size() < 2 || !parse_unsigned(words[1], st.shots)) {
        return protocol_error("STAT? reply without a shot number", reply);
    }
    for (std::size_t i = 2; i < words.size(); ++i) {
        if (words[i] == "Armed") st.armed = true;
        if (words[i] == "MemB") st.memory_b = true;
    }
    return st;
}

std::string format_status(const RecorderStatus& status) {
    std::string s = "Shots " + std::to_string(status.shots);
    if (status.armed) s += " Armed";
    if (status.memory_b) s += " MemB";
    return line(std::move(s));
}

Result<RecorderType> parse_trtype(std::string_view reply) {
    if (auto s = check_reply_text(reply); !s) return s.error();
    const auto w = split_words(reply);
    // TRTYPE ADC Bits a PC Bits p FIFOLength n binwidth w ID id HWCAP h binshift s
    if (w.size() < 11 || w[0] != "TRTYPE" || w[1] != "ADC" || w[2] != "Bits" || w[4] != "PC" ||
        w[5] != "Bits" || w[7] != "FIFOLength" || w[9] != "binwidth") {
        return protocol_error("TRTYPE? reply not understood", reply);
    }
    RecorderType t;
    if (!parse_unsigned(w[3], t.adc_bits) || !parse_unsigned(w[6], t.pc_bits) ||
        !parse_unsigned(w[8], t.fifo_length) || !parse_double(w[10], t.bin_width)) {
        return protocol_error("TRTYPE? reply has a field that is not a number", reply);
    }
    if (t.adc_bits < 8 || t.adc_bits > 24 || t.pc_bits > 16) {
        return protocol_error("TRTYPE? reply gives impossible bit widths", reply);
    }
    for (std::size_t i = 11; i + 1 < w.size(); i += 2) {
        if (w[i] == "ID") t.id = std::string(w[i + 1]);
        if (w[i] == "HWCAP") t.hwcap = std::string(w[i + 1]);
        if (w[i] == "binshift" && !parse_double(w[i + 1], t.bin_shift)) {
            return protocol_error("TRTYPE? reply has a binshift that is not a number", reply);
        }
    }
    return t;
}

std::string format_trtype(const RecorderType& t) {
    char width[64];
    std::snprintf(width, sizeof width, "%g", t.bin_width);
    char shift[64];
    std::snprintf(shift, sizeof shift, "%g", t.bin_shift);
    return line("TRTYPE ADC Bits " + std::to_string(t.adc_bits) + " PC Bits " +
                std::to_string(t.pc_bits) + " FIFOLength " + std::to_string(t.fifo_length) +
                " binwidth " + width + " ID " + t.id + " HWCAP " + t.hwcap + " binshift " + shift);
}

Result<std::vector<std::uint16_t>> decode_words(std::span<const std::uint8_t> bytes) {
    if (bytes.size() % 2 != 0) {
        return make_error(errc::protocol, "data block of " + std::to_string(bytes.size()) +
                                              " bytes is not whole words");
    }
    std::vector<std::uint16_t> words(bytes.size() / 2);
    for (std::size_t i = 0; i < words.size(); ++i) {
        words[i] = static_cast<std::uint16_t>(bytes[2 * i] | (bytes[2 * i + 1] << 8));
    }
    return words;
}

void append_words(std::span<const std::uint16_t> words, std::vector<std::uint8_t>& out) {
    out.reserve(out.size() + 2 * words.size());
    for (const std::uint16_t w : words) {
        out.push_back(static_cast<std::uint8_t>(w & 0xFFu));
        out.push_back(static_cast<std::uint8_t>(w >> 8));
    }
}

bool analog_needs_high_word(unsigned adc_bits, std::uint32_t shots) noexcept {
    return adc_bits == 16 && shots > 4096;
}

bool photon_needs_high_word(unsigned pc_bits, std::uint32_t shots) noexcept {
    // Counter widths of Licel's recorders and the shots beyond which the 15-bit word can
    // overflow; Choice: other widths scale as 2^16 / 2^pc_bits.
    if (pc_bits == 0 || pc_bits >= 16) return true;
    const std::uint32_t limit = 65536u >> pc_bits;
    return shots > limit;
}

std::uint64_t max_analog_sum(unsigned adc_bits) noexcept {
    return adc_bits == 16 ? 0xFFFF'FFFFull : 0x00FF'FFFFull;
}

Result<AnalogSums> combine_analog(std::span<const std::uint16_t> lsw,
                                  std::span<const std::uint16_t> msw,
                                  std::span<const std::uint16_t> phm, unsigned adc_bits) {
    if (lsw.size() != msw.size() || (!phm.empty() && phm.size() != lsw.size())) {
        return make_error(errc::protocol, "analog data blocks differ in length: LSW " +
                                              std::to_string(lsw.size()) + ", MSW " +
                                              std::to_string(msw.size()) + ", PHM " +
                                              std::to_string(phm.size()));
    }
    AnalogSums out;
    out.sums.resize(lsw.size());
    for (std::size_t i = 0; i < lsw.size(); ++i) {
        const std::uint64_t lo = lsw[i];
        const std::uint64_t hi = msw[i];
        std::uint64_t sum = 0;
        bool clip = false;
        if (adc_bits == 16) {
            sum = lo + ((hi & 0x0FFFu) << 16) + ((hi & 0xE000u) << 15);
            if (!phm.empty()) sum += (static_cast<std::uint64_t>(phm[i]) & 0x0100u) << 23;
            clip = (hi & 0x1000u) != 0;
        } else {
            sum = lo + ((hi & 0x00FFu) << 16);
            clip = (hi & 0x0100u) != 0;
        }
        out.sums[i] = sum;
        if (clip) ++out.clipped_bins;
    }
    return out;
}

void split_analog(std::span<const std::uint64_t> sums, std::span<const std::uint8_t> clipped,
                  unsigned adc_bits, std::vector<std::uint16_t>& lsw,
                  std::vector<std::uint16_t>& msw, std::vector<std::uint16_t>& phm) {
    const std::uint64_t top = max_analog_sum(adc_bits);
    lsw.resize(sums.size());
    msw.resize(sums.size());
    phm.resize(sums.size(), 0);
    for (std::size_t i = 0; i < sums.size(); ++i) {
        const bool over = sums[i] > top;
        const std::uint64_t s = std::min(sums[i], top);
        const bool clip = over || (i < clipped.size() && clipped[i] != 0);
        lsw[i] = static_cast<std::uint16_t>(s & 0xFFFFu);
        if (adc_bits == 16) {
            std::uint64_t hi = ((s >> 16) & 0x0FFFu) | (((s >> 28) & 0x7u) << 13);
            if (clip) hi |= 0x1000u;
            msw[i] = static_cast<std::uint16_t>(hi);
            if ((s >> 31) & 1u) phm[i] = static_cast<std::uint16_t>(phm[i] | 0x0100u);
        } else {
            std::uint64_t hi = (s >> 16) & 0x00FFu;
            if (clip) hi |= 0x0100u;
            msw[i] = static_cast<std::uint16_t>(hi);
        }
    }
}

Result<std::vector<std::uint32_t>> combine_photon(std::span<const std::uint16_t> pho,
                                                  std::span<const std::uint16_t> phm) {
    if (!phm.empty() && phm.size() != pho.size()) {
        return make_error(errc::protocol, "photon data blocks differ in length: PHO " +
                                              std::to_string(pho.size()) + ", PHM " +
                                              std::to_string(phm.size()));
    }
    std::vector<std::uint32_t> out(pho.size());
    for (std::size_t i = 0; i < pho.size(); ++i) {
        out[i] = phm.empty() ? (pho[i] & 0x7FFFu)
                             : static_cast<std::uint32_t>(pho[i]) + ((phm[i] & 0x00FFu) << 16);
    }
    return out;
}

void split_photon(std::span<const std::uint32_t> counts, bool use_high_word,
                  std::vector<std::uint16_t>& pho, std::vector<std::uint16_t>& phm) {
    pho.resize(counts.size());
    phm.resize(counts.size(), 0);
    for (std::size_t i = 0; i < counts.size(); ++i) {
        if (use_high_word) {
            const std::uint32_t c = std::min<std::uint32_t>(counts[i], 0x00FF'FFFFu);
            pho[i] = static_cast<std::uint16_t>(c & 0xFFFFu);
            phm[i] = static_cast<std::uint16_t>((phm[i] & 0xFF00u) | (c >> 16));
        } else {
            pho[i] =
                counts[i] > 0x7FFFu ? std::uint16_t{0xFFFF} : static_cast<std::uint16_t>(counts[i]);
        }
    }
}

std::string mpush_command(const PushRequest& request) {
    std::string s = "MPUSH " + std::to_string(request.shots);
    for (const auto& d : request.datasets) {
        s += ' ';
        s += std::to_string(d.recorder);
        s += ' ';
        s += std::to_string(d.words);
        s += ' ';
        s += dataset_name(d.dataset);
        s += ' ';
        s += d.memory;
    }
    return line(std::move(s));
}

Result<PushRequest> parse_mpush_command(std::string_view text) {
    const auto w = split_words(text);
    const auto bad = [&](std::string what) {
        return make_error(errc::protocol, "MPUSH: " + what + " in " + quoted(text));
    };
    if (w.empty() || w[0] != "MPUSH") return bad("not an MPUSH command");
    PushRequest r;
    if (w.size() < 2 || !parse_unsigned(w[1], r.shots) || r.shots < kMinShots ||
        r.shots > kMaxShots) {
        return bad("the shots are not a number in [" + std::to_string(kMinShots) + ", " +
                   std::to_string(kMaxShots) + "]");
    }
    if ((w.size() - 2) % 4 != 0 || w.size() == 2)
        return bad("the datasets are not groups of <device> <words> <dataset> <memory>");
    if ((w.size() - 2) / 4 > kMaxPushDatasets)
        return bad("more than " + std::to_string(kMaxPushDatasets) + " datasets");
    for (std::size_t i = 2; i < w.size(); i += 4) {
        PushDataset d;
        const auto dataset = parse_dataset(w[i + 2]);
        if (!parse_unsigned(w[i], d.recorder) || d.recorder > 15)
            return bad("device '" + std::string(w[i]) + "' is not 0..15");
        if (!parse_unsigned(w[i + 1], d.words) || d.words < 2 || d.words > kMaxBins)
            return bad("words '" + std::string(w[i + 1]) + "' are not 2.." +
                       std::to_string(kMaxBins));
        if (!dataset) return bad("dataset '" + std::string(w[i + 2]) + "' is unknown");
        if (w[i + 3].size() != 1 || !valid_memory(w[i + 3][0]))
            return bad("memory '" + std::string(w[i + 3]) + "' is not A..D");
        d.dataset = *dataset;
        d.memory = w[i + 3][0];
        r.datasets.push_back(d);
    }
    return r;
}

std::size_t push_frame_bytes(std::span<const PushDataset> layout) noexcept {
    std::size_t n = 6;
    for (const auto& d : layout) n += 2 + 2 * static_cast<std::size_t>(d.words);
    return n;
}

std::uint32_t push_shots(std::uint16_t shot_word) noexcept {
    return shot_word >= 2 ? shot_word - 2u : 0u;
}

std::uint16_t push_shot_word(std::uint32_t shots) noexcept {
    return static_cast<std::uint16_t>(std::min<std::uint32_t>(shots + 2u, 0xFFFFu));
}

void append_push_frame(const PushFrame& frame, std::vector<std::uint8_t>& out) {
    out.push_back(0xFF);
    out.push_back(0xFF);
    for (int b = 0; b < 4; ++b)
        out.push_back(static_cast<std::uint8_t>((frame.timestamp_ms >> (8 * b)) & 0xFFu));
    for (std::size_t i = 0; i < frame.blocks.size(); ++i) {
        const std::uint16_t shots = i < frame.shot_words.size() ? frame.shot_words[i] : 0;
        out.push_back(static_cast<std::uint8_t>(shots & 0xFFu));
        out.push_back(static_cast<std::uint8_t>(shots >> 8));
        append_words(frame.blocks[i], out);
    }
}

Result<PushFrame> parse_push_frame(std::span<const std::uint8_t> bytes,
                                   std::span<const PushDataset> layout) {
    const std::size_t expected = push_frame_bytes(layout);
    if (bytes.size() != expected) {
        return make_error(errc::protocol, "push frame of " + std::to_string(bytes.size()) +
                                              " bytes where the MPUSH layout gives " +
                                              std::to_string(expected));
    }
    if (bytes[0] != 0xFF || bytes[1] != 0xFF) {
        return make_error(errc::protocol, "push frame: offset 0: no 0xFF 0xFF delimiter");
    }
    const auto word = [&](std::size_t at) {
        return static_cast<std::uint16_t>(bytes[at] | (bytes[at + 1] << 8));
    };
    PushFrame f;
    f.timestamp_ms =
        static_cast<std::uint32_t>(bytes[2]) | (static_cast<std::uint32_t>(bytes[3]) << 8) |
        (static_cast<std::uint32_t>(bytes[4]) << 16) | (static_cast<std::uint32_t>(bytes[5]) << 24);
    std::size_t at = 6;
    for (const auto& d : layout) {
        f.shot_words.push_back(word(at));
        at += 2;
        std::vector<std::uint16_t> block(d.words);
        for (std::size_t i = 0; i < block.size(); ++i, at += 2) block[i] = word(at);
        f.blocks.push_back(std::move(block));
    }
    return f;
}

Result<std::vector<std::uint64_t>> combine_squared(
    std::span<const std::vector<std::uint16_t>> words_low_first) {
    std::vector<std::uint64_t> out;
    if (words_low_first.empty()) return out;
    const std::size_t n = words_low_first[0].size();
    for (const auto& w : words_low_first) {
        if (w.size() != n) {
            return make_error(errc::protocol,
                              "squared data blocks differ in length: " + std::to_string(n) +
                                  " and " + std::to_string(w.size()));
        }
    }
    out.assign(n, 0);
    for (std::size_t part = 0; part < words_low_first.size() && part < 4; ++part) {
        for (std::size_t i = 0; i < n; ++i)
            out[i] |= static_cast<std::uint64_t>(words_low_first[part][i]) << (16 * part);
    }
    return out;
}

void split_squared(std::span<const std::uint64_t> squares, unsigned parts,
                   std::vector<std::vector<std::uint16_t>>& out) {
    parts = std::clamp(parts, 1u, 4u);
    const std::uint64_t top = parts == 4 ? ~0ull : (1ull << (16 * parts)) - 1;
    out.assign(parts, std::vector<std::uint16_t>(squares.size(), 0));
    for (std::size_t i = 0; i < squares.size(); ++i) {
        const std::uint64_t v = std::min(squares[i], top);
        for (unsigned p = 0; p < parts; ++p)
            out[p][i] = static_cast<std::uint16_t>((v >> (16 * p)) & 0xFFFFu);
    }
}

double standard_error(double sum, double sum_of_squares, std::uint32_t shots) noexcept {
    if (shots < 2) return 0.0;
    const double n = static_cast<double>(shots);
    const double var = (sum_of_squares - sum * sum / n) / (n - 1.0);
    if (!(var > 0.0)) return 0.0;
    return std::sqrt(var / n);
}

double analog_mv(std::uint64_t sum, std::uint32_t shots, double input_range_mv,
                 unsigned adc_bits) noexcept {
    const double n = shots == 0 ? 1.0 : static_cast<double>(shots);
    return static_cast<double>(sum) / n * input_range_mv /
           std::ldexp(1.0, static_cast<int>(adc_bits));
}

double photon_rate_mhz(double counts, std::uint32_t shots, double bin_width_m) noexcept {
    const double n = shots == 0 ? 1.0 : static_cast<double>(shots);
    return counts / n * (150.0 / bin_width_m);
}

}  // namespace lidar::drivers::licel::protocol
