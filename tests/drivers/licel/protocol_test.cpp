// The Licel codec on literal bytes and lines: commands, replies, the data words' byte
// order and bit layout, and the conversions of the programming manual's subsec. 5.3.
#include "licel/protocol.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace lidar::drivers::licel::protocol {
namespace {

TEST(LicelProtocol, CommandsAreCrLfTerminatedAscii) {
    EXPECT_EQ(select_command(3), "SELECT 3\r\n");
    EXPECT_EQ(clear_command(), "CLEAR\r\n");
    EXPECT_EQ(start_command(), "START\r\n");
    EXPECT_EQ(stop_command(), "STOP\r\n");
    EXPECT_EQ(status_command(), "STAT?\r\n");
    EXPECT_EQ(trtype_command(), "TRTYPE?\r\n");
    EXPECT_EQ(set_max_shots_command(4000), "SETMAXSHOTS 4000\r\n");
    EXPECT_EQ(data_command(0, 4097, Dataset::photon, 'A'), "DATA? 0 4097 PC A\r\n");
    EXPECT_EQ(parse_dataset("PHO"), Dataset::photon);
    EXPECT_EQ(data_command(2, 17, Dataset::analog_msw, 'B'), "DATA? 2 17 MSW B\r\n");
    EXPECT_EQ(parse_dataset("PC"), Dataset::photon);
    EXPECT_EQ(parse_dataset("PHM"), Dataset::high_word);
    EXPECT_FALSE(parse_dataset("XYZ").has_value());
}

TEST(LicelProtocol, ExecutedRepliesAndRefusals) {
    EXPECT_TRUE(expect_executed("START executed", "START").ok());
    EXPECT_TRUE(expect_executed("CLEAR Memory executed", "CLEAR").ok());
    EXPECT_TRUE(expect_executed("SELECT 0 executed", "SELECT 0").ok());
    const auto unknown = expect_executed("FOO unknown command", "FOO");
    ASSERT_FALSE(unknown.ok());
    EXPECT_EQ(unknown.error().code, licel_errc::unknown_command);
    const auto device = expect_executed("Device ID 3 is currently not supported", "SELECT 3");
    ASSERT_FALSE(device.ok());
    EXPECT_EQ(device.error().code, licel_errc::no_such_recorder);
    const auto failed = expect_executed("RANGE failed for TR -1, Can't write", "RANGE 0");
    ASSERT_FALSE(failed.ok());
    EXPECT_EQ(failed.error().code, licel_errc::command_failed);
    EXPECT_EQ(&failed.error().code.category(), &licel_category());
    const auto binary = expect_executed(std::string("ST\x01\xff"
                                                    "executed",
                                                    12),
                                        "START");
    ASSERT_FALSE(binary.ok());
    EXPECT_EQ(binary.error().code, errc::protocol);
}

TEST(LicelProtocol, StatusLines) {
    auto armed = parse_status("Shots 1234 Armed");
    ASSERT_TRUE(armed.ok());
    EXPECT_EQ(armed.value().shots, 1234u);
    EXPECT_TRUE(armed.value().armed);
    EXPECT_FALSE(armed.value().memory_b);
    auto idle = parse_status("Shots 40000 MemB");
    ASSERT_TRUE(idle.ok());
    EXPECT_EQ(idle.value().shots, 40000u);
    EXPECT_FALSE(idle.value().armed);
    EXPECT_TRUE(idle.value().memory_b);
    EXPECT_EQ(parse_status("Shots").error().code, errc::protocol);
    EXPECT_EQ(parse_status("Shots 12x").error().code, errc::protocol);
    EXPECT_EQ(parse_status("Hello").error().code, errc::protocol);
    EXPECT_EQ(parse_status(std::string("\x01\xfe\x80Sh\x7f\x02ots", 9)).error().code,
              errc::protocol);
    EXPECT_EQ(parse_status("STAT? failed for TR -1, Can't write").error().code,
              licel_errc::command_failed);
    EXPECT_EQ(format_status({77, true, false}), "Shots 77 Armed\r\n");
    EXPECT_EQ(format_status({77, false, true}), "Shots 77 MemB\r\n");
}

TEST(LicelProtocol, RecorderTypeLine) {
    auto t = parse_trtype(
        "TRTYPE ADC Bits 16 PC Bits 8 FIFOLength 32768 binwidth 3.75 ID 12 HWCAP 0x3F binshift "
        "2.5");
    ASSERT_TRUE(t.ok()) << t.error().describe();
    EXPECT_EQ(t.value().adc_bits, 16u);
    EXPECT_EQ(t.value().pc_bits, 8u);
    EXPECT_EQ(t.value().fifo_length, 32768u);
    EXPECT_DOUBLE_EQ(t.value().bin_width, 3.75);
    EXPECT_EQ(t.value().id, "12");
    EXPECT_EQ(t.value().hwcap, "0x3F");
    EXPECT_DOUBLE_EQ(t.value().bin_shift, 2.5);
    // What the server prints, the driver reads back.
    auto back = parse_trtype(
        std::string(format_trtype(t.value())).substr(0, format_trtype(t.value()).size() - 2));
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(back.value().adc_bits, 16u);
    EXPECT_EQ(
        parse_trtype("TRTYPE ADC Bits twelve PC Bits 4 FIFOLength 1 binwidth 7.5").error().code,
        errc::protocol);
    EXPECT_EQ(parse_trtype("TRTYPE? unknown command").error().code, errc::protocol);
}

TEST(LicelProtocol, WordsAreLittleEndian) {
    const std::vector<std::uint8_t> bytes{0x34, 0x12, 0xCD, 0xAB, 0x01, 0x00};
    auto w = decode_words(bytes);
    ASSERT_TRUE(w.ok());
    EXPECT_EQ(w.value(), (std::vector<std::uint16_t>{0x1234, 0xABCD, 0x0001}));
    std::vector<std::uint8_t> out;
    append_words(w.value(), out);
    EXPECT_EQ(out, bytes);
    const std::vector<std::uint8_t> odd{0x01, 0x02, 0x03};
    EXPECT_EQ(decode_words(odd).error().code, errc::protocol);
}

TEST(LicelProtocol, AnalogTwelveBitLayout) {
    // LSW 0x5678, MSW 0x0112: sum 0x12'5678, clip flag (bit 8) set; second bin unclipped.
    const std::vector<std::uint8_t> lsw_bytes{0x78, 0x56, 0xFF, 0xFF};
    const std::vector<std::uint8_t> msw_bytes{0x12, 0x01, 0xFF, 0x00};
    auto lsw = decode_words(lsw_bytes);
    auto msw = decode_words(msw_bytes);
    auto s = combine_analog(lsw.value(), msw.value(), {}, 12);
    ASSERT_TRUE(s.ok());
    EXPECT_EQ(s.value().sums, (std::vector<std::uint64_t>{0x12'5678, 0xFF'FFFF}));
    EXPECT_EQ(s.value().clipped_bins, 1u);
}

TEST(LicelProtocol, AnalogSixteenBitLayout) {
    // MSW bits 0-11 -> sum bits 16-27, bit 12 clip, bits 13-15 -> sum bits 28-30, PHM bit 8
    // -> sum bit 31.
    const std::vector<std::uint16_t> lsw{0x0001, 0xFFFF};
    const std::vector<std::uint16_t> msw{0xF00F, 0x0FFF};
    const std::vector<std::uint16_t> phm{0x0100, 0x0000};
    auto s = combine_analog(lsw, msw, phm, 16);
    ASSERT_TRUE(s.ok());
    EXPECT_EQ(s.value().sums[0], 0x0000'0001ull + 0x000F'0000ull + 0x7000'0000ull + 0x8000'0000ull);
    EXPECT_EQ(s.value().sums[1], 0x0FFF'FFFFull);
    EXPECT_EQ(s.value().clipped_bins, 1u);
    EXPECT_EQ(combine_analog(lsw, std::vector<std::uint16_t>{1}, {}, 16).error().code,
              errc::protocol);
}

TEST(LicelProtocol, AnalogSplitInvertsCombine) {
    for (const unsigned bits : {12u, 16u}) {
        const std::vector<std::uint64_t> sums{0,         1,           65535,      65536,
                                              0xFF'FFFF, 0x1234'5678, 0xFFFF'FFFF};
        const std::vector<std::uint8_t> clipped{0, 1, 0, 0, 0, 0, 0};
        std::vector<std::uint16_t> lsw, msw, phm;
        split_analog(sums, clipped, bits, lsw, msw, phm);
        auto back = combine_analog(lsw, msw, phm, bits);
        ASSERT_TRUE(back.ok());
        for (std::size_t i = 0; i < sums.size(); ++i) {
            EXPECT_EQ(back.value().sums[i], std::min(sums[i], max_analog_sum(bits)))
                << bits << " " << i;
        }
        // Bin 1 is flagged; on 12 bits the saturated bins are flagged too.
        EXPECT_EQ(back.value().clipped_bins, bits == 12 ? 3u : 1u);
    }
}

TEST(LicelProtocol, PhotonWords) {
    // Without PHM bit 15 is a flag and masked off; with PHM the low byte is bits 16-23.
    const std::vector<std::uint16_t> pho{0x8005, 0x7FFF};
    auto plain = combine_photon(pho, {});
    ASSERT_TRUE(plain.ok());
    EXPECT_EQ(plain.value(), (std::vector<std::uint32_t>{5, 0x7FFF}));
    const std::vector<std::uint16_t> phm{0x0103, 0x0000};
    auto full = combine_photon(pho, phm);
    ASSERT_TRUE(full.ok());
    EXPECT_EQ(full.value(), (std::vector<std::uint32_t>{0x3'8005, 0x7FFF}));
    EXPECT_TRUE(photon_needs_high_word(4, 4097));
    EXPECT_FALSE(photon_needs_high_word(4, 4096));
    EXPECT_TRUE(photon_needs_high_word(8, 257));
    EXPECT_TRUE(analog_needs_high_word(16, 4097));
    EXPECT_FALSE(analog_needs_high_word(12, 60000));

    const std::vector<std::uint32_t> counts{0, 1, 0x7FFF, 0x8000, 0x12'3456};
    std::vector<std::uint16_t> lo, hi;
    split_photon(counts, true, lo, hi);
    EXPECT_EQ(combine_photon(lo, hi).value(), counts);
    lo.clear();
    hi.clear();
    split_photon(counts, false, lo, hi);
    EXPECT_EQ(combine_photon(lo, {}).value(),
              (std::vector<std::uint32_t>{0, 1, 0x7FFF, 0x7FFF, 0x7FFF}));  // saturated
}

TEST(LicelProtocol, ConversionsOfTheProgrammingManual) {
    // Full scale every shot: 4096 codes x 1000 shots on a 12-bit, 500 mV recorder = 500 mV.
    EXPECT_DOUBLE_EQ(analog_mv(4096ull * 1000, 1000, 500.0, 12), 500.0);
    EXPECT_DOUBLE_EQ(analog_mv(65536ull * 10, 10, 20.0, 16), 20.0);
    EXPECT_DOUBLE_EQ(analog_mv(100, 0, 500.0, 12), 100.0 * 500.0 / 4096.0);  // 0 shots as 1
    // 150 counts in 10 shots in 7.5-m bins (50 ns): 15 counts per 50 ns = 300 MHz.
    EXPECT_DOUBLE_EQ(photon_rate_mhz(150.0, 10, 7.5), 300.0);
}

TEST(LicelProtocol, TheLibrarysCommandSet) {
    EXPECT_EQ(idn_command(), "*IDN?\r\n");
    EXPECT_EQ(capabilities_command(), "CAP?\r\n");
    EXPECT_EQ(select_none_command(), "SELECT -1\r\n");
    const unsigned list[] = {0, 3, 12};
    EXPECT_EQ(select_command(std::span<const unsigned>(list)), "SELECT 0,3,12\r\n");
    EXPECT_EQ(continue_command(), "CONTINUE\r\n");
    EXPECT_EQ(multi_start_command(), "MSTART\r\n");
    EXPECT_EQ(multi_stop_command(), "MSTOP\r\n");
    EXPECT_EQ(multi_clear_command(), "MCLEAR\r\n");
    EXPECT_EQ(multi_continue_command(), "MCONTINUE\r\n");
    EXPECT_EQ(slave_command(), "SLAVE\r\n");
    EXPECT_EQ(shot_limit_command(true), "LIMIT 64K\r\n");
    EXPECT_EQ(shot_limit_command(false), "LIMIT 4K\r\n");
    EXPECT_EQ(range_command(500.0), "RANGE 0\r\n");
    EXPECT_EQ(range_command(100.0), "RANGE 1\r\n");
    EXPECT_EQ(range_command(20.0), "RANGE 2\r\n");
    EXPECT_FALSE(range_command(50.0).has_value());
    EXPECT_EQ(range_reply_phrase(100.0), "set to -100mV");
    EXPECT_EQ(threshold_command(true), "THRESHOLD 1\r\n");
    EXPECT_EQ(discriminator_command(8), "DISC 8\r\n");
    EXPECT_EQ(data_command(1, 4001, Dataset::analog_sq_high, 'D'), "DATA? 1 4001 A2H D\r\n");
    for (const char* name : {"PC", "LSW", "MSW", "PHM", "A2L", "A2M", "A2H", "P2L", "P2M"}) {
        const auto d = parse_dataset(name);
        ASSERT_TRUE(d.has_value()) << name;
        EXPECT_EQ(dataset_name(*d), name);
    }
    EXPECT_TRUE(valid_memory('C'));
    EXPECT_FALSE(valid_memory('E'));
}

TEST(LicelProtocol, AppendedTextIsToleratedAndRefusalsAreNamed) {
    EXPECT_TRUE(expect_executed("START executed dbg 0x3 t=12", "START").ok());
    EXPECT_TRUE(expect_reply("RANGE set to -100mV  [ch1]", "RANGE 1", "set to -100mV").ok());
    const auto wrong = expect_reply("RANGE set to -500mV", "RANGE 1", "set to -100mV");
    ASSERT_FALSE(wrong.ok());
    EXPECT_EQ(wrong.error().code, licel_errc::unexpected_reply);
    EXPECT_NE(wrong.error().message.find("expected 'set to -100mV'"), std::string::npos);
    EXPECT_EQ(expect_reply("DISC failed: level out of range", "DISC 99", "set to").error().code,
              licel_errc::command_failed);
    const auto st = parse_status("Shots 4094 Armed dbg=7");
    ASSERT_TRUE(st.ok());
    EXPECT_EQ(st.value().shots, 4094U);
    EXPECT_TRUE(st.value().armed);
    const auto caps = parse_capabilities("CAP TR PMT APD");
    ASSERT_TRUE(caps.ok());
    EXPECT_EQ(caps.value(), (std::vector<std::string>{"TR", "PMT", "APD"}));
    EXPECT_FALSE(parse_capabilities("IDN TR").ok());
}

TEST(LicelProtocol, PushCommandAndFrames) {
    // As Licel's library writes it (device padded to two characters) and as this driver does.
    const auto r = parse_mpush_command("MPUSH 150  0 16000 LSW A  0 16000 MSW A  3 8000 PC B");
    ASSERT_TRUE(r.ok()) << r.error().describe();
    EXPECT_EQ(r.value().shots, 150U);
    ASSERT_EQ(r.value().datasets.size(), 3U);
    EXPECT_EQ(r.value().datasets[2], (PushDataset{3, 8000, Dataset::photon, 'B'}));
    EXPECT_EQ(mpush_command(r.value()), "MPUSH 150 0 16000 LSW A 0 16000 MSW A 3 8000 PC B\r\n");
    const auto again = parse_mpush_command(mpush_command(r.value()).substr(0, 47));
    EXPECT_FALSE(again.ok());  // a cut group
    for (const char* bad : {"MPUSH", "MPUSH 1 0 10 PC A", "MPUSH 100 16 10 PC A",
                            "MPUSH 100 0 1 PC A", "MPUSH 100 0 10 PC E", "MPUSH 100 0 10 XY A",
                            "MPUSH 70000 0 10 PC A", "MPUSH x 0 10 PC A"}) {
        EXPECT_FALSE(parse_mpush_command(bad).ok()) << bad;
    }
    const std::vector<PushDataset> layout{{0, 3, Dataset::analog_lsw, 'A'},
                                          {0, 2, Dataset::photon, 'A'}};
    PushFrame f;
    f.timestamp_ms = 0x01020304;
    f.shot_words = {push_shot_word(150), push_shot_word(150)};
    f.blocks = {{0, 0x1234, 0xFFFF}, {0, 7}};
    std::vector<std::uint8_t> bytes;
    append_push_frame(f, bytes);
    ASSERT_EQ(bytes.size(), push_frame_bytes(layout));
    EXPECT_EQ(bytes, (std::vector<std::uint8_t>{0xFF, 0xFF, 0x04, 0x03, 0x02, 0x01, 152, 0, 0, 0,
                                                0x34, 0x12, 0xFF, 0xFF, 152,  0,    0,   0, 7, 0}));
    const auto back = parse_push_frame(bytes, layout);
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(back.value().timestamp_ms, f.timestamp_ms);
    EXPECT_EQ(back.value().blocks, f.blocks);
    EXPECT_EQ(push_shots(back.value().shot_words[0]), 150U);
    bytes[0] = 0xFE;
    EXPECT_FALSE(parse_push_frame(bytes, layout).ok());
    bytes[0] = 0xFF;
    bytes.pop_back();
    EXPECT_FALSE(parse_push_frame(bytes, layout).ok());
}

TEST(LicelProtocol, SquaredDataAndTheStandardError) {
    const std::vector<std::uint64_t> squares{
        0, 1, 0xFFFF, 0x1'0000, 0xABCD'1234'5678ull, 0xFFFF'FFFF'FFFFull, 0x1'0000'0000'0000ull};
    std::vector<std::vector<std::uint16_t>> parts;
    split_squared(squares, 3, parts);
    ASSERT_EQ(parts.size(), 3U);
    const auto back = combine_squared(parts);
    ASSERT_TRUE(back.ok());
    for (std::size_t i = 0; i + 1 < squares.size(); ++i) EXPECT_EQ(back.value()[i], squares[i]);
    EXPECT_EQ(back.value().back(), 0xFFFF'FFFF'FFFFull);  // saturates at 48 bits
    parts[1].pop_back();
    EXPECT_FALSE(combine_squared(parts).ok());
    // Shots of 1, 2, 3: mean 2, sample variance 1, standard error sqrt(1/3).
    EXPECT_NEAR(standard_error(6.0, 14.0, 3), std::sqrt(1.0 / 3.0), 1e-15);
    EXPECT_EQ(standard_error(6.0, 14.0, 1), 0.0);
    EXPECT_EQ(standard_error(6.0, 11.0, 3), 0.0);  // below sum^2 / n: rounding, not a variance
}

}  // namespace
}  // namespace lidar::drivers::licel::protocol
