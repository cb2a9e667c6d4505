#include "licel_file.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <limits>
#include <optional>
#include <stdexcept>
#include <system_error>

#include "persistence.hpp"

namespace lidar::daemon {

namespace fs = std::filesystem;
using Clock = std::chrono::system_clock;

namespace {

// "Licel Raw Data Format": header lines are (at least) 80 characters including CR LF.
constexpr std::size_t header_line_width = 78;
constexpr const char* crlf = "\r\n";

// snprintf into a std::string; the attribute lets the compiler check every format.
[[gnu::format(printf, 1, 2)]] std::string printf_string(const char* format, ...) {
    char buffer[256];
    std::va_list args;
    va_start(args, format);
    const int n = std::vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    if (n < 0 || static_cast<std::size_t>(n) >= sizeof buffer) {
        throw std::invalid_argument("licel file: header field too long");
    }
    return std::string(buffer, static_cast<std::size_t>(n));
}

void add_header_line(std::string& out, std::string line) {
    if (line.size() < header_line_width) line.resize(header_line_width, ' ');
    out += line;
    out += crlf;
}

struct CivilTime {
    int year;
    unsigned month, day;
    long hours, minutes, seconds;
    long hundredths;
};

CivilTime civil(Clock::time_point t) {
    using namespace std::chrono;
    const auto day = floor<days>(t);
    const year_month_day ymd{day};
    const auto in_day = floor<milliseconds>(t - day);
    const hh_mm_ss<milliseconds> hms{in_day};
    return CivilTime{static_cast<int>(ymd.year()),
                     static_cast<unsigned>(ymd.month()),
                     static_cast<unsigned>(ymd.day()),
                     static_cast<long>(hms.hours().count()),
                     static_cast<long>(hms.minutes().count()),
                     static_cast<long>(hms.seconds().count()),
                     static_cast<long>(hms.subseconds().count() / 10)};
}

// "dd/mm/yyyy hh:mm:ss" (line 2 of the header).
std::string header_time(Clock::time_point t) {
    const CivilTime c = civil(t);
    return printf_string("%02u/%02u/%04d %02ld:%02ld:%02ld", c.day, c.month, c.year, c.hours,
                         c.minutes, c.seconds);
}

std::int32_t saturate_to_int32(double x) {
    const double r = std::round(x);
    if (r >= static_cast<double>(std::numeric_limits<std::int32_t>::max())) {
        return std::numeric_limits<std::int32_t>::max();
    }
    if (r <= static_cast<double>(std::numeric_limits<std::int32_t>::min())) {
        return std::numeric_limits<std::int32_t>::min();
    }
    return static_cast<std::int32_t>(r);
}

void append_int32_le(std::string& out, std::int32_t value) {
    const auto u = static_cast<std::uint32_t>(value);
    for (int shift = 0; shift < 32; shift += 8) {
        out += static_cast<char>((u >> shift) & 0xFFu);
    }
}

[[noreturn]] void invalid(const std::string& field, const std::string& what) {
    throw std::invalid_argument("licel file: " + field + ": " + what);
}

void require_finite(double x, const char* field) {
    if (!std::isfinite(x)) invalid(field, "not a finite number");
}

void validate(const drivers::AcquiredProfile& p, const LicelFileMetadata& m) {
    if (p.photon_counts.empty() && p.analog_mv.empty()) {
        invalid("profile", "has neither photon counts nor analog data");
    }
    if (m.site.empty()) invalid("site", "empty");
    for (const char c : m.site) {
        if (c == '/' || c == '"' || static_cast<unsigned char>(c) <= ' ' ||
            static_cast<unsigned char>(c) >= 0x7F) {
            invalid("site",
                    "\"" + m.site + "\" must be printable ASCII without spaces, '/' or '\"'");
        }
    }
    if (m.prefix.empty() || m.prefix.size() > 2) invalid("prefix", "must be one or two letters");
    for (const char c : m.prefix) {
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'))) {
            invalid("prefix", "must be one or two letters");
        }
    }
    require_finite(m.altitude_m, "altitude_m");
    require_finite(m.longitude_deg, "longitude_deg");
    require_finite(m.latitude_deg, "latitude_deg");
    require_finite(m.zenith_deg, "zenith_deg");
    require_finite(m.azimuth_deg, "azimuth_deg");
    require_finite(m.stage_position_um, "stage_position_um");
    require_finite(m.discriminator_level, "discriminator_level");
    if (!(m.repetition_rate_hz >= 0.0 && m.repetition_rate_hz < 10000.0)) {
        invalid("repetition_rate_hz", "must be in [0, 10000)");
    }
    if (!(m.analog_input_range_mv > 0.0 && std::isfinite(m.analog_input_range_mv))) {
        invalid("analog_input_range_mv", "must be > 0");
    }
    if (m.adc_bits < 1 || m.adc_bits > 31) invalid("adc_bits", "must be in 1..31");
    if (m.recorder > 15) invalid("recorder", "must be in 0..15");
    if (m.pmt_high_voltage_v > 9999) invalid("pmt_high_voltage_v", "must be in 0..9999");
    const std::string_view polarisations = "oprsl";
    if (polarisations.find(m.polarisation) == std::string_view::npos) {
        invalid("polarisation", "must be one of o, p, s, r, l");
    }
    if (!(p.bin_width_m > 0.0 && p.bin_width_m < 100.0)) {
        invalid("bin_width_m", "must be in (0, 100) m");
    }
    if (!(p.wavelength_nm > 0.0 && p.wavelength_nm < 99999.5)) {
        invalid("wavelength_nm", "must be in (0, 99999] nm");
    }
    if (p.end < p.start) invalid("end", "before start");
    for (std::size_t i = 0; i < p.photon_counts.size(); ++i) {
        if (!std::isfinite(p.photon_counts[i])) {
            invalid("photon_counts[" + std::to_string(i) + "]", "not a finite number");
        }
    }
    for (std::size_t i = 0; i < p.analog_mv.size(); ++i) {
        if (!std::isfinite(p.analog_mv[i])) {
            invalid("analog_mv[" + std::to_string(i) + "]", "not a finite number");
        }
    }
}

std::string dataset_line(bool photon_counting, std::size_t bins, const drivers::AcquiredProfile& p,
                         const LicelFileMetadata& m) {
    // Analog input range in volts, discriminator level as given ("Licel Raw Data Format";
    // widths as RMlicel.cpp writes them: %05.3f and %06.4f).
    const std::string level = photon_counting
                                  ? printf_string("%06.4f", m.discriminator_level)
                                  : printf_string("%05.3f", m.analog_input_range_mv / 1000.0);
    return printf_string("1 %u 1 %05zu 1 %04u %04.2f %05ld.%c 0 0 00 000 %02u %06u %s %s%X",
                         photon_counting ? 1u : 0u, bins, m.pmt_high_voltage_v, p.bin_width_m,
                         std::lround(p.wavelength_nm), m.polarisation,
                         photon_counting ? 0u : m.adc_bits, static_cast<unsigned>(p.shots),
                         level.c_str(), photon_counting ? "BC" : "BT", m.recorder);
}

// --- parsing -------------------------------------------------------------------------

class ParseError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

// Splits a header line at white space; a "quoted field" (line 2's custom field) is one
// token, kept with its quotes.
std::vector<std::string_view> tokens(std::string_view line) {
    std::vector<std::string_view> out;
    std::size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
        if (i >= line.size()) break;
        std::size_t end = i;
        if (line[i] == '"') {
            end = line.find('"', i + 1);
            end = end == std::string_view::npos ? line.size() : end + 1;
        } else {
            while (end < line.size() && line[end] != ' ' && line[end] != '\t') ++end;
        }
        out.push_back(line.substr(i, end - i));
        i = end;
    }
    return out;
}

template <class Int>
std::optional<Int> to_int(std::string_view s) {
    if (!s.empty() && s.front() == '+') s.remove_prefix(1);
    Int value{};
    const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
    if (ec != std::errc{} || ptr != s.data() + s.size()) return std::nullopt;
    return value;
}

// Some Licel installations write a decimal comma (RMlicel.cpp accepts it); so do we.
std::optional<double> to_double(std::string_view s) {
    std::string text(s);
    for (char& c : text) {
        if (c == ',') c = '.';
    }
    std::string_view v = text;
    if (!v.empty() && v.front() == '+') v.remove_prefix(1);
    double value = 0.0;
    const auto [ptr, ec] = std::from_chars(v.data(), v.data() + v.size(), value);
    if (ec != std::errc{} || ptr != v.data() + v.size()) return std::nullopt;
    return value;
}

// A fixed-width field of decimal digits only ("07", "2026"). from_chars alone would also
// take a minus sign (and to_int a plus), which no Licel time field has.
std::optional<int> digits(std::string_view s) {
    if (s.empty() || s.size() > 4) return std::nullopt;
    int value = 0;
    for (const char c : s) {
        if (c < '0' || c > '9') return std::nullopt;
        value = value * 10 + (c - '0');
    }
    return value;
}

// The years every second of which Clock::time_point holds (1678..2261 with libstdc++'s
// nanoseconds since 1970): header times are accepted in these years only.
constexpr int year_of(std::chrono::sys_days d) {
    return static_cast<int>(std::chrono::year_month_day{d}.year());
}
constexpr int first_year =
    year_of(std::chrono::ceil<std::chrono::days>(Clock::time_point::min())) + 1;
constexpr int last_year =
    year_of(std::chrono::floor<std::chrono::days>(Clock::time_point::max())) - 1;
static_assert(first_year <= 1970 && last_year >= 2100, "a clock too narrow for lidar data");

bool looks_like_date(std::string_view s) {
    return s.size() == 10 && s[2] == '/' && s[5] == '/';
}

struct Header {
    std::string_view what;
    std::size_t line_number = 0;

    [[noreturn]] void fail(const std::string& message) const {
        throw ParseError(std::string(what) + ": line " + std::to_string(line_number) + ": " +
                         message);
    }
    template <class Int>
    Int integer(std::string_view token, const char* field) const {
        const auto v = to_int<Int>(token);
        if (!v) fail(std::string(field) + " \"" + std::string(token) + "\" is not an integer");
        return *v;
    }
    double real(std::string_view token, const char* field) const {
        const auto v = to_double(token);
        if (!v) fail(std::string(field) + " \"" + std::string(token) + "\" is not a number");
        return *v;
    }
    // "dd/mm/yyyy hh:mm:ss" as a time point. Every field is checked before any arithmetic:
    // a year outside what Clock::time_point holds would overflow its conversion to the
    // clock's nanoseconds (undefined behaviour, a wrong time in practice).
    Clock::time_point time(std::string_view date, std::string_view clock, const char* field) const {
        using namespace std::chrono;
        const std::string text =
            std::string(field) + " \"" + std::string(date) + " " + std::string(clock) + "\"";
        if (!looks_like_date(date) || clock.size() != 8 || clock[2] != ':' || clock[5] != ':') {
            fail(text + " is not dd/mm/yyyy hh:mm:ss");
        }
        const auto dd = digits(date.substr(0, 2));
        const auto mm = digits(date.substr(3, 2));
        const auto yyyy = digits(date.substr(6, 4));
        const auto h = digits(clock.substr(0, 2));
        const auto m = digits(clock.substr(3, 2));
        const auto s = digits(clock.substr(6, 2));
        if (!dd || !mm || !yyyy || !h || !m || !s) fail(text + " is not dd/mm/yyyy hh:mm:ss");
        const auto out_of_range = [&](const char* name, int value, int lo, int hi) {
            if (value < lo || value > hi) {
                fail(text + ": " + name + " " + std::to_string(value) + " is outside " +
                     std::to_string(lo) + ".." + std::to_string(hi));
            }
        };
        out_of_range("year", *yyyy, first_year, last_year);
        out_of_range("month", *mm, 1, 12);
        out_of_range("hour", *h, 0, 23);
        out_of_range("minute", *m, 0, 59);
        out_of_range("second", *s, 0, 60);  // 60: a leap second, as UTC writes it
        const year_month_day ymd{year{*yyyy}, month{static_cast<unsigned>(*mm)},
                                 day{static_cast<unsigned>(*dd)}};
        if (!ymd.ok()) fail(text + ": day " + std::to_string(*dd) + " is not in that month");
        return sys_days{ymd} + hours{*h} + minutes{*m} + seconds{*s};
    }
};

}  // namespace

double LicelDataset::analog_mv(std::size_t i) const {
    if (shots == 0) return 0.0;
    return static_cast<double>(raw.at(i)) / static_cast<double>(shots) * input_range_mv /
           std::ldexp(1.0, static_cast<int>(adc_bits));
}

std::string licel_file_name(std::string_view prefix, Clock::time_point t) {
    const CivilTime c = civil(t);
    return std::string(prefix) + printf_string("%02d%X%02u%02ld.%02ld%02ld%02ld", c.year % 100,
                                               c.month, c.day, c.hours, c.minutes, c.seconds,
                                               c.hundredths);
}

std::string format_licel_file(const std::string& file_name, const drivers::AcquiredProfile& profile,
                              const LicelFileMetadata& meta) {
    validate(profile, meta);
    const bool analog = !profile.analog_mv.empty();
    const bool photon = !profile.photon_counts.empty();
    const unsigned datasets = (analog ? 1u : 0u) + (photon ? 1u : 0u);

    std::string out;
    out.reserve(5 * 80 + 4 * (profile.analog_mv.size() + profile.photon_counts.size()) + 8);
    add_header_line(out, file_name);
    add_header_line(
        out, printf_string("%-8s ", meta.site.c_str()) + header_time(profile.start) + " " +
                 header_time(profile.end) +
                 printf_string(" %04ld %011.6f %011.6f %05.1f %05.1f "
                               "\"stage_position_um=%.3f\"",
                               std::lround(meta.altitude_m), meta.longitude_deg, meta.latitude_deg,
                               meta.zenith_deg, meta.azimuth_deg, meta.stage_position_um));
    add_header_line(out, printf_string("%07u %04ld 0000000 0000 %02u 0000000 0000 0000000 0000",
                                       static_cast<unsigned>(profile.shots),
                                       std::lround(meta.repetition_rate_hz), datasets));
    if (analog) add_header_line(out, dataset_line(false, profile.analog_mv.size(), profile, meta));
    if (photon) {
        add_header_line(out, dataset_line(true, profile.photon_counts.size(), profile, meta));
    }
    out += crlf;

    if (analog) {
        // raw = mV * shots * 2^bits / range_mV: the recorder's summed ADC counts.
        const double counts_per_mv = static_cast<double>(profile.shots) *
                                     std::ldexp(1.0, static_cast<int>(meta.adc_bits)) /
                                     meta.analog_input_range_mv;
        for (const double mv : profile.analog_mv) {
            append_int32_le(out, saturate_to_int32(mv * counts_per_mv));
        }
        out += crlf;
    }
    if (photon) {
        for (const double counts : profile.photon_counts) {
            append_int32_le(out, saturate_to_int32(counts));
        }
        out += crlf;
    }
    return out;
}

fs::path write_licel_file(const fs::path& dir, const drivers::AcquiredProfile& profile,
                          const LicelFileMetadata& meta) {
    validate(profile, meta);
    using namespace std::chrono_literals;
    for (int attempt = 0; attempt < 100; ++attempt) {
        const std::string name = licel_file_name(meta.prefix, profile.start + attempt * 10ms);
        const fs::path path = dir / name;
        std::error_code ec;
        if (fs::exists(path, ec)) continue;
        if (create_file_atomically(path, format_licel_file(name, profile, meta))) return path;
    }
    throw std::runtime_error("write " +
                             (dir / licel_file_name(meta.prefix, profile.start)).string() +
                             ": this name and the next 99 are taken");
}

namespace {

// Line 2: site (possibly with spaces: everything before the first date, as
// atmospheric_lidar and RMlicel.cpp read it), times, position, angles, custom field.
void read_location(Header& h, const std::vector<std::string_view>& t, LicelFile& file) {
    std::size_t i = 0;
    while (i < t.size() && !looks_like_date(t[i])) {
        if (!file.site.empty()) file.site += ' ';
        file.site += t[i];
        ++i;
    }
    if (i + 8 > t.size()) {
        h.fail(
            "expected site, start and stop date and time, altitude, longitude, "
            "latitude and zenith angle");
    }
    file.start = h.time(t[i], t[i + 1], "start time");
    file.stop = h.time(t[i + 2], t[i + 3], "stop time");
    file.altitude_m = h.real(t[i + 4], "altitude");
    file.longitude_deg = h.real(t[i + 5], "longitude");
    file.latitude_deg = h.real(t[i + 6], "latitude");
    file.zenith_deg = h.real(t[i + 7], "zenith angle");
    for (std::size_t k = i + 8; k < t.size(); ++k) {
        if (t[k].front() == '"') {
            std::string_view c = t[k].substr(1);
            if (!c.empty() && c.back() == '"') c.remove_suffix(1);
            file.custom = std::string(c);
        } else if (k == i + 8) {
            // The azimuth (current format); older files have other numbers here
            // (temperature and pressure follow it), which are not kept.
            file.azimuth_deg = h.real(t[k], "azimuth angle");
        }
    }
}

// A dataset description line (16 fields).
LicelDataset read_dataset(Header& h, const std::vector<std::string_view>& t) {
    LicelDataset d;
    const auto type = h.integer<unsigned>(t[1], "dataset type");
    // 0 analog, 1 photon counting, 2 and 3 their squared sums, 4 power meter,
    // 5 overflow (Licel's Python LicelFileReader, dataSet.dataType).
    d.photon_counting = type == 1 || type == 3;
    d.laser = h.integer<unsigned>(t[2], "laser");
    d.bins = h.integer<unsigned>(t[3], "number of bins");
    d.pmt_high_voltage_v = h.integer<unsigned>(t[5], "PMT high voltage");
    d.bin_width_m = h.real(t[6], "bin width");
    const std::size_t dot = t[7].find('.');
    if (dot == std::string_view::npos || dot + 2 != t[7].size()) {
        h.fail("wavelength \"" + std::string(t[7]) + "\" is not like 00532.o");
    }
    d.wavelength_nm = h.integer<unsigned>(t[7].substr(0, dot), "wavelength");
    d.polarisation = t[7][dot + 1];
    d.adc_bits = h.integer<unsigned>(t[12], "ADC bits");
    d.shots = h.integer<std::uint32_t>(t[13], "dataset shots");
    const double level = h.real(t[14], "input range / discriminator level");
    d.input_range_mv = (type == 0 || type == 2) ? level * 1000.0 : level;
    d.recorder_id = std::string(t[15]);
    return d;
}

}  // namespace

LicelFile parse_licel_file(std::string_view bytes, std::string_view what) {
    Header h{what};
    std::size_t offset = 0;
    // The next header line without its CR LF (or LF).
    const auto next_line = [&]() -> std::string_view {
        ++h.line_number;
        const std::size_t end = bytes.find('\n', offset);
        if (end == std::string_view::npos) h.fail("missing (file ends in the header)");
        std::string_view line = bytes.substr(offset, end - offset);
        if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
        offset = end + 1;
        return line;
    };

    LicelFile file;
    // Line 1: the file name.
    {
        const auto t = tokens(next_line());
        if (t.empty()) h.fail("no file name");
        file.file_name = std::string(t[0]);
    }
    // Line 2: site, times, position, angles, custom field.
    read_location(h, tokens(next_line()), file);
    // Line 3: laser 1 shots and rate, laser 2 shots and rate, number of datasets, ...
    std::size_t datasets = 0;
    {
        const auto t = tokens(next_line());
        if (t.size() < 5) h.fail("expected laser shots and rates and the number of datasets");
        file.shots = h.integer<std::uint32_t>(t[0], "laser 1 shots");
        file.rate_hz = h.real(t[1], "laser 1 repetition rate");
        datasets = h.integer<unsigned>(t[4], "number of datasets");
    }
    for (std::size_t n = 0; n < datasets; ++n) {
        const auto t = tokens(next_line());
        if (t.size() < 16) {
            h.fail("dataset " + std::to_string(n + 1) + ": expected 16 fields, found " +
                   std::to_string(t.size()));
        }
        file.datasets.push_back(read_dataset(h, t));
    }
    // The CR LF that ends the header.
    ++h.line_number;
    if (bytes.substr(offset, 2) == crlf) {
        offset += 2;
    } else if (bytes.substr(offset, 1) == "\n") {
        offset += 1;
    } else {
        h.fail("expected the empty line (CR LF) that ends the header");
    }
    // Data: per dataset, bins x int32 little endian, then CR LF.
    for (std::size_t n = 0; n < file.datasets.size(); ++n) {
        LicelDataset& d = file.datasets[n];
        const std::size_t size = std::size_t{d.bins} * 4;
        if (bytes.size() - offset < size) {
            throw ParseError(std::string(what) + ": offset " + std::to_string(offset) +
                             ": dataset " + std::to_string(n + 1) + " (" + d.recorder_id +
                             ") needs " + std::to_string(size) + " bytes, the file has " +
                             std::to_string(bytes.size() - offset));
        }
        d.raw.resize(d.bins);
        for (std::size_t i = 0; i < d.bins; ++i) {
            std::uint32_t u = 0;
            for (std::size_t b = 0; b < 4; ++b) {
                u |= std::uint32_t{static_cast<unsigned char>(bytes[offset + 4 * i + b])}
                     << (8 * b);
            }
            d.raw[i] = static_cast<std::int32_t>(u);
        }
        offset += size;
        const bool last = n + 1 == file.datasets.size();
        if (bytes.substr(offset, 2) == crlf) {
            offset += 2;
        } else if (!(last && offset == bytes.size())) {
            throw ParseError(std::string(what) + ": offset " + std::to_string(offset) +
                             ": expected CR LF after dataset " + std::to_string(n + 1) + " (" +
                             d.recorder_id + ")");
        }
    }
    return file;
}

LicelFile read_licel_file(const fs::path& path) {
    const std::optional<std::string> bytes = read_file_if_exists(path);
    if (!bytes) throw std::system_error(ENOENT, std::generic_category(), "read " + path.string());
    return parse_licel_file(*bytes, path.string());
}

}  // namespace lidar::daemon
