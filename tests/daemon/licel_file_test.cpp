#include "licel_file.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>

#include "test_support.hpp"

namespace lidar::daemon {
namespace {

using namespace std::chrono;
using test::entries;
using test::ScratchDir;
using test::slurp;
using ::testing::HasSubstr;

// A header line as the format has it: padded with spaces to 78 characters, then CR LF.
std::string line(const std::string& text) {
    std::string padded = text;
    if (padded.size() < 78) padded.resize(78, ' ');
    return padded + "\r\n";
}

// The reference profile: 2026-03-15 12:34:56.780 UTC, 10 s, 1000 shots at 10 Hz, five bins.
drivers::AcquiredProfile reference_profile() {
    drivers::AcquiredProfile p;
    p.analog_mv = {0.0, 1.0, 250.0, -0.5, 499.9};
    p.photon_counts = {0.0, 1.0, 2.6, 1e12, 12345.0};
    p.bin_width_m = 3.75;
    p.shots = 1000;
    p.wavelength_nm = 532.0;
    p.start = sys_days{2026y / March / 15} + 12h + 34min + 56s + 780ms;
    p.end = p.start + 10s;
    p.source = "sim";
    return p;
}

LicelFileMetadata reference_metadata() {
    LicelFileMetadata m;
    m.altitude_m = 100.0;
    m.longitude_deg = 8.123456;
    m.latitude_deg = 49.876543;
    m.repetition_rate_hz = 10.0;
    m.stage_position_um = 25000.5;
    m.analog_input_range_mv = 500.0;
    m.adc_bits = 12;
    return m;
}

const std::string reference_header =
    line("a2631512.345678") +
    line(
        "lidar-focus 15/03/2026 12:34:56 15/03/2026 12:35:06 0100 0008.123456 0049.876543 "
        "000.0 000.0 \"stage_position_um=25000.500\"") +
    line("0001000 0010 0000000 0000 02 0000000 0000 0000000 0000") +
    line("1 0 1 00005 1 0000 3.75 00532.o 0 0 00 000 12 001000 0.500 BT0") +
    line("1 1 1 00005 1 0000 3.75 00532.o 0 0 00 000 00 001000 0.0000 BC0") + "\r\n";

std::int32_t word_at(const std::string& bytes, std::size_t offset) {
    std::uint32_t u = 0;
    for (std::size_t b = 0; b < 4; ++b) {
        u |= std::uint32_t{static_cast<unsigned char>(bytes.at(offset + b))} << (8 * b);
    }
    return static_cast<std::int32_t>(u);
}

TEST(LicelFileName, FollowsTheLicelConvention) {
    // "a" yy M(hex) dd hh "." mm ss hundredths ("Licel Raw Data Format", line 1).
    EXPECT_EQ(licel_file_name("a", reference_profile().start), "a2631512.345678");
    EXPECT_EQ(licel_file_name("b", sys_days{2009y / December / 1} + 23h + 5min + 7s + 99ms),
              "b09C0123.050709");
}

TEST(LicelFile, HeaderMatchesTheReferenceText) {
    const std::string bytes =
        format_licel_file("a2631512.345678", reference_profile(), reference_metadata());
    ASSERT_GE(bytes.size(), reference_header.size());
    EXPECT_EQ(bytes.substr(0, reference_header.size()), reference_header);
}

TEST(LicelFile, DataWordsAreLittleEndianInt32FollowedByCrLf) {
    const std::string bytes =
        format_licel_file("a2631512.345678", reference_profile(), reference_metadata());
    const std::size_t analog = reference_header.size();
    // Analog: raw = mV * shots * 2^12 / 500 mV = 8192 per mV.
    EXPECT_EQ(bytes.substr(analog, 12), std::string("\x00\x00\x00\x00"
                                                    "\x00\x20\x00\x00"
                                                    "\x00\x40\x1F\x00",
                                                    12));
    EXPECT_EQ(word_at(bytes, analog + 12), -4096);  // -0.5 mV
    EXPECT_EQ(bytes.substr(analog + 12, 4), std::string("\x00\xF0\xFF\xFF", 4));
    EXPECT_EQ(word_at(bytes, analog + 16), 4095181);  // 499.9 mV * 8192 = 4095180.8
    EXPECT_EQ(bytes.substr(analog + 20, 2), "\r\n");

    const std::size_t photon = analog + 22;
    EXPECT_EQ(word_at(bytes, photon), 0);
    EXPECT_EQ(word_at(bytes, photon + 4), 1);
    EXPECT_EQ(word_at(bytes, photon + 8), 3);  // 2.6 rounds to 3
    EXPECT_EQ(word_at(bytes, photon + 12), std::numeric_limits<std::int32_t>::max());  // 1e12
    EXPECT_EQ(word_at(bytes, photon + 16), 12345);
    EXPECT_EQ(bytes.substr(photon + 20), "\r\n");  // and nothing after it
}

TEST(LicelFile, RoundTripKeepsHeaderFieldsTimesAndRawValues) {
    ScratchDir dir;
    drivers::AcquiredProfile p = reference_profile();
    p.analog_mv.clear();
    p.photon_counts.clear();
    for (int i = 0; i < 4096; ++i) {
        p.analog_mv.push_back(200.0 + 150.0 * std::sin(0.01 * i) - 0.001 * i);
        p.photon_counts.push_back(3.3 * i);
    }
    p.bin_width_m = 7.5;
    p.shots = 4321;
    p.wavelength_nm = 1064.0;
    LicelFileMetadata m = reference_metadata();
    m.site = "Hamburg1";
    m.longitude_deg = -9.876543;
    m.latitude_deg = -33.123456;
    m.zenith_deg = 12.5;
    m.azimuth_deg = 271.3;
    m.adc_bits = 16;
    m.analog_input_range_mv = 100.0;
    m.recorder = 11;
    m.polarisation = 's';
    m.pmt_high_voltage_v = 850;
    m.discriminator_level = 8.0;

    const auto path = write_licel_file(dir.path(), p, m);
    EXPECT_EQ(path.filename(), "a2631512.345678");
    const LicelFile f = read_licel_file(path);

    EXPECT_EQ(f.file_name, "a2631512.345678");
    EXPECT_EQ(f.site, "Hamburg1");
    // The header holds whole seconds.
    EXPECT_EQ(f.start, floor<seconds>(p.start));
    EXPECT_EQ(f.stop, floor<seconds>(p.end));
    EXPECT_EQ(f.shots, 4321u);
    EXPECT_EQ(f.rate_hz, 10.0);
    EXPECT_EQ(f.altitude_m, 100.0);
    // Written with six decimals, so equal to 1e-6 deg; zenith and azimuth with one.
    EXPECT_NEAR(f.longitude_deg, -9.876543, 1e-9);
    EXPECT_NEAR(f.latitude_deg, -33.123456, 1e-9);
    EXPECT_NEAR(f.zenith_deg, 12.5, 1e-9);
    EXPECT_NEAR(f.azimuth_deg, 271.3, 1e-9);
    EXPECT_EQ(f.custom, "stage_position_um=25000.500");

    ASSERT_EQ(f.datasets.size(), 2u);
    const LicelDataset& a = f.datasets[0];
    const LicelDataset& c = f.datasets[1];
    EXPECT_FALSE(a.photon_counting);
    EXPECT_TRUE(c.photon_counting);
    for (const LicelDataset* d : {&a, &c}) {
        EXPECT_EQ(d->bins, 4096u);
        EXPECT_EQ(d->raw.size(), 4096u);
        EXPECT_EQ(d->bin_width_m, 7.5);
        EXPECT_EQ(d->wavelength_nm, 1064.0);
        EXPECT_EQ(d->polarisation, 's');
        EXPECT_EQ(d->shots, 4321u);
        EXPECT_EQ(d->pmt_high_voltage_v, 850u);
        EXPECT_EQ(d->laser, 1u);
    }
    EXPECT_EQ(a.adc_bits, 16u);
    EXPECT_EQ(c.adc_bits, 0u);
    EXPECT_EQ(a.input_range_mv, 100.0);
    EXPECT_EQ(c.input_range_mv, 8.0);
    EXPECT_EQ(a.recorder_id, "BTB");
    EXPECT_EQ(c.recorder_id, "BCB");

    // Analog: the stored sum is the nearest integer to mV * shots * 2^bits / range, so
    // within half an ADC count of the sum; back in mV that is at most
    // 0.5 * range / 2^bits / shots. The test allows one count.
    const double mv_per_count = 100.0 / 65536.0 / 4321.0;
    for (std::size_t i = 0; i < 4096; ++i) {
        const double exact = p.analog_mv[i] * 4321.0 * 65536.0 / 100.0;
        ASSERT_LE(std::abs(a.raw[i] - exact), 0.5) << "bin " << i;
        ASSERT_NEAR(a.analog_mv(i), p.analog_mv[i], mv_per_count) << "bin " << i;
        ASSERT_EQ(c.raw[i], static_cast<std::int32_t>(std::round(3.3 * static_cast<double>(i))))
            << "bin " << i;
    }
}

TEST(LicelFile, AnalogSumsSaturateAtInt32Limits) {
    drivers::AcquiredProfile p = reference_profile();
    p.photon_counts.clear();
    p.shots = 1000000;  // 1e6 shots * 500 mV * 8192 / mV > 2^31
    p.analog_mv = {500.0, -500.0, 1.0};
    const std::string bytes = format_licel_file("a", p, reference_metadata());
    const LicelFile f = parse_licel_file(bytes, "memory");
    ASSERT_EQ(f.datasets.size(), 1u);
    EXPECT_EQ(f.datasets[0].raw[0], std::numeric_limits<std::int32_t>::max());
    EXPECT_EQ(f.datasets[0].raw[1], std::numeric_limits<std::int32_t>::min());
    EXPECT_EQ(f.datasets[0].raw[2], 8192000);
}

TEST(LicelFile, ProfilesWithTheSameStartGetDistinctNames) {
    ScratchDir dir;
    const auto first = write_licel_file(dir.path(), reference_profile(), reference_metadata());
    const auto second = write_licel_file(dir.path(), reference_profile(), reference_metadata());
    EXPECT_EQ(first.filename(), "a2631512.345678");
    EXPECT_EQ(second.filename(), "a2631512.345679");  // the next hundredth
    EXPECT_EQ(read_licel_file(second).file_name, "a2631512.345679");
    EXPECT_EQ(entries(dir.path()),
              (std::vector<std::string>{"a2631512.345678", "a2631512.345679"}));
}

TEST(LicelFile, RejectsProfilesItCannotWrite) {
    drivers::AcquiredProfile empty = reference_profile();
    empty.analog_mv.clear();
    empty.photon_counts.clear();
    EXPECT_THROW((void)format_licel_file("a", empty, reference_metadata()), std::invalid_argument);

    drivers::AcquiredProfile nan = reference_profile();
    nan.photon_counts[2] = std::numeric_limits<double>::quiet_NaN();
    try {
        (void)format_licel_file("a", nan, reference_metadata());
        FAIL() << "expected std::invalid_argument";
    } catch (const std::invalid_argument& e) {
        EXPECT_THAT(e.what(), HasSubstr("photon_counts[2]"));
    }

    LicelFileMetadata spaced = reference_metadata();
    spaced.site = "two words";
    EXPECT_THROW((void)format_licel_file("a", reference_profile(), spaced), std::invalid_argument);
}

TEST(LicelFile, WriteIntoAMissingDirectoryThrowsWithThePath) {
    ScratchDir dir;
    test::spit(dir.path() / "regular", "x");
    const auto target = dir.path() / "regular" / "sub";  // parent is a regular file
    try {
        (void)write_licel_file(target, reference_profile(), reference_metadata());
        FAIL() << "expected std::runtime_error";
    } catch (const std::runtime_error& e) {
        EXPECT_THAT(e.what(), HasSubstr((target / "a2631512.345678").string()));
        EXPECT_THAT(e.what(), HasSubstr("Not a directory"));
    }
    EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"regular"});
}

TEST(LicelFile, WriteFailingPartWayLeavesNoTemporaryFile) {
    ScratchDir dir;
    {
        test::FileSizeLimit limit(100);  // the header alone is longer
        ASSERT_TRUE(limit.ok());
        try {
            (void)write_licel_file(dir.path(), reference_profile(), reference_metadata());
            FAIL() << "expected std::runtime_error";
        } catch (const std::runtime_error& e) {
            EXPECT_THAT(e.what(), HasSubstr((dir.path() / "a2631512.345678").string()));
            EXPECT_THAT(e.what(), HasSubstr("File too large"));
        }
    }
    EXPECT_TRUE(entries(dir.path()).empty());
}

TEST(LicelFile, WriteIntoAReadOnlyDirectoryThrows) {
    if (::geteuid() == 0) {
        GTEST_SKIP() << "running as root, which may write into a read-only directory; "
                        "WriteFailingPartWayLeavesNoTemporaryFile covers the failure path";
    }
    ScratchDir dir;
    std::filesystem::permissions(
        dir.path(), std::filesystem::perms::owner_read | std::filesystem::perms::owner_exec);
    EXPECT_THROW((void)write_licel_file(dir.path(), reference_profile(), reference_metadata()),
                 std::runtime_error);
    std::filesystem::permissions(dir.path(), std::filesystem::perms::owner_all);
    EXPECT_TRUE(entries(dir.path()).empty());
}

TEST(LicelFileParser, ReadsAFileInTheOlderLayout) {
    // Line 2 with one-decimal coordinates, a two-digit zenith, then temperature and
    // pressure (as in RMlicel.cpp's example); LF-only header lines.
    const std::string header =
        "RM10C0320.283\n"
        "Manaus 03/12/2010 20:27:30 03/12/2010 20:28:30 0100 -060.0 -003.1 -90 00 30.0 1013.0\n"
        "0000599 0010 0000000 0010 02\n"
        "1 0 1 00002 1 0990 7.50 00355.o 0 0 00 000 12 000599 0.500 BT0\n"
        "1 1 1 00002 1 0990 7.50 00355.o 0 0 00 000 00 000599 3.1746 BC0\n"
        "\r\n";
    const std::string data = std::string("\x01\x00\x00\x00\xFF\xFF\xFF\xFF\r\n", 10) +
                             std::string("\x10\x00\x00\x00\x00\x01\x00\x00\r\n", 10);
    const LicelFile f = parse_licel_file(header + data, "old");
    EXPECT_EQ(f.site, "Manaus");
    EXPECT_EQ(f.start, sys_days{2010y / December / 3} + 20h + 27min + 30s);
    EXPECT_EQ(f.longitude_deg, -60.0);
    EXPECT_EQ(f.zenith_deg, -90.0);
    EXPECT_EQ(f.shots, 599u);
    ASSERT_EQ(f.datasets.size(), 2u);
    EXPECT_EQ(f.datasets[0].input_range_mv, 500.0);
    EXPECT_EQ(f.datasets[0].raw, (std::vector<std::int32_t>{1, -1}));
    EXPECT_EQ(f.datasets[1].input_range_mv, 3.1746);
    EXPECT_EQ(f.datasets[1].raw, (std::vector<std::int32_t>{16, 256}));
}

TEST(LicelFileParser, ReportsTheLineOrOffsetOfAMalformedFile) {
    const std::string good =
        format_licel_file("a2631512.345678", reference_profile(), reference_metadata());

    std::string bad_date = good;
    bad_date.replace(bad_date.find("15/03/2026"), 10, "15/13/2026");
    EXPECT_THAT([&] { (void)parse_licel_file(bad_date, "f"); },
                ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("f: line 2: start time")));

    std::string bad_dataset = good;
    bad_dataset.replace(bad_dataset.find("00532.o"), 7, "00532xo");
    EXPECT_THAT([&] { (void)parse_licel_file(bad_dataset, "f"); },
                ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("f: line 4: wavelength")));

    const std::string truncated = good.substr(0, reference_header.size() + 30);
    EXPECT_THAT([&] { (void)parse_licel_file(truncated, "f"); },
                ::testing::ThrowsMessage<std::runtime_error>(
                    HasSubstr("f: offset " + std::to_string(reference_header.size() + 22) +
                              ": dataset 2 (BC0) needs 20 bytes")));

    std::string no_separator = good;
    no_separator[reference_header.size() + 20] = 'x';
    EXPECT_THAT(
        [&] { (void)parse_licel_file(no_separator, "f"); },
        ::testing::ThrowsMessage<std::runtime_error>(HasSubstr(
            "offset " + std::to_string(reference_header.size() + 20) + ": expected CR LF")));

    EXPECT_THAT([&] { (void)parse_licel_file(good.substr(0, 100), "f"); },
                ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("f: line 2: missing")));
}

// Header times far outside what the clock holds used to overflow the conversion to its
// nanoseconds (UBSan: signed integer overflow; otherwise a wrong start time, silently);
// signs slipped through as digits. Each is now a format error naming the field.
TEST(LicelFileParser, RejectsDatesAndTimesOutOfRangeNamingTheField) {
    const std::string good =
        format_licel_file("a2631512.345678", reference_profile(), reference_metadata());
    const std::string start = "15/03/2026 12:34:56";
    const std::string stop = "15/03/2026 12:35:06";
    const auto with = [&](const std::string& from, const std::string& to) {
        std::string bytes = good;
        bytes.replace(bytes.find(from), from.size(), to);
        return bytes;
    };
    const struct {
        std::string from, to, message;
    } cases[] = {
        {start, "15/03/9999 12:34:56",
         "f: line 2: start time \"15/03/9999 12:34:56\": year 9999 is outside"},
        {stop, "15/03/0000 12:35:06",
         "f: line 2: stop time \"15/03/0000 12:35:06\": year 0 is outside"},
        {start, "15/03/2026 24:34:56",
         "start time \"15/03/2026 24:34:56\": hour 24 is outside 0..23"},
        {start, "15/03/2026 12:60:56", "start time \"15/03/2026 12:60:56\": minute 60 is outside"},
        {start, "15/03/2026 12:34:61", "start time \"15/03/2026 12:34:61\": second 61 is outside"},
        {start, "15/00/2026 12:34:56", "start time \"15/00/2026 12:34:56\": month 0 is outside"},
        {start, "31/04/2026 12:34:56", "start time \"31/04/2026 12:34:56\": day 31 is not in"},
        {start, "15/03/2026 -1:34:56", "start time \"15/03/2026 -1:34:56\" is not dd/mm/yyyy"},
        {start, "15/03/-999 12:34:56", "start time \"15/03/-999 12:34:56\" is not dd/mm/yyyy"},
        {start, "+5/03/2026 12:34:56", "start time \"+5/03/2026 12:34:56\" is not dd/mm/yyyy"},
    };
    for (const auto& c : cases) {
        EXPECT_THAT([&] { (void)parse_licel_file(with(c.from, c.to), "f"); },
                    ::testing::ThrowsMessage<std::runtime_error>(HasSubstr(c.message)))
            << c.to;
    }

    // The ends of the accepted range, a leap second included, parse to the exact time.
    const LicelFile early = parse_licel_file(with(start, "01/01/1678 00:00:00"), "f");
    EXPECT_EQ(early.start, sys_days{1678y / January / 1});
    const LicelFile late = parse_licel_file(with(stop, "31/12/2261 23:59:60"), "f");
    EXPECT_EQ(late.stop, sys_days{2262y / January / 1});
}

TEST(LicelFileParser, ReadOfAMissingFileNamesThePath) {
    ScratchDir dir;
    const auto path = dir.path() / "nothing";
    EXPECT_THAT([&] { (void)read_licel_file(path); },
                ::testing::ThrowsMessage<std::runtime_error>(HasSubstr(path.string())));
}

}  // namespace
}  // namespace lidar::daemon
