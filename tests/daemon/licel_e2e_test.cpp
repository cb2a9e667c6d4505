// lidar-focusd with the Licel driver against lidar-sim-licel (a real TCP peer speaking the
// controller's protocol), everything else simulated: what a recorded file says of the
// recorder comes from the recorder and the laser, not from placeholders.
#include <fstream>
#include <sstream>

#include "../drivers/licel/server_process.hpp"
#include "e2e_support.hpp"

namespace lidar::e2e {
namespace {

using drivers::licel::test::ServerProcess;

// The default configuration with its simulated digitizer replaced by a Licel recorder.
fs::path licel_config(const fs::path& dir, std::uint16_t port, const std::string& licel_keys) {
    std::ifstream in(std::string(LIDAR_SOURCE_DIR) + "/config/default.toml");
    std::string text((std::istreambuf_iterator<char>(in)), {});
    const std::string from = "[digitizer]\ndriver = \"sim\"\n\n[digitizer.sim]\nseed = 1\n";
    const auto at = text.find(from);
    EXPECT_NE(at, std::string::npos);
    if (at != std::string::npos) {
        text.replace(at, from.size(),
                     "[digitizer]\ndriver = \"licel\"\n\n[digitizer.licel]\nhost = \"127.0.0.1\"\n"
                     "port = " +
                         std::to_string(port) + "\n" + licel_keys);
    }
    fs::create_directories(dir);
    const fs::path file = dir / "licel.toml";
    std::ofstream(file) << text;
    return file;
}

// The header line of each dataset of a Licel file (line 4 on).
std::vector<std::string> dataset_lines(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::vector<std::string> lines;
    std::string line;
    for (int i = 0; i < 3 && std::getline(in, line); ++i) {
    }
    while (std::getline(in, line) && line.size() > 2 && line != "\r") lines.push_back(line);
    return lines;
}

TEST(LicelDaemon, ARecordedFileSaysTheRecordersBitsAndNumber) {
    // A 16-bit recorder numbered 3, its ADC bits left for TRTYPE? to tell (adc_bits = 0).
    ServerProcess server({"--time-scale", "20", "--recorder", "3", "--adc-bits", "16"});
    const auto dir = temp_dir("licel");
    const auto file = licel_config(dir, server.port(), "recorder = 3\nadc_bits = 0\n");
    Daemon d(dir, {"--config", file.string()});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    ASSERT_TRUE(c.call("laser.arm").contains("result")) << d.log();
    // The laser runs at 2000 Hz, not at the configured acquisition rate of 4000 Hz.
    json::object rate;
    rate["rate_hz"] = 2000.0;
    ASSERT_TRUE(c.call("laser.start", rate).contains("result")) << d.log();
    json::object shots;
    shots["shots"] = 500;
    const auto id = operation_of(c.call("acquire.profile", shots));
    const auto done = c.wait_note("operation.done", id, 60s);
    ASSERT_TRUE(done) << d.log();
    const auto& r = done->at("params").as_object().at("result").as_object();
    ASSERT_TRUE(r.at("file").is_string()) << json::serialize(*done) << d.log();
    const std::string path(r.at("file").as_string());
    std::ifstream in(path, std::ios::binary);
    std::string line3;
    for (int i = 0; i < 3; ++i) std::getline(in, line3);
    // Line 3: laser 1 shots (7 digits) and its rate (4 digits).
    EXPECT_EQ(line3.substr(0, 12), "0000500 2000") << line3;
    const auto lines = dataset_lines(path);
    ASSERT_EQ(lines.size(), 2U);
    // Analog first: ADC bits 16 (field 13), recorder BT3; photon counting BC3.
    EXPECT_NE(lines[0].find(" 16 "), std::string::npos) << lines[0];
    EXPECT_NE(lines[0].find("BT3"), std::string::npos) << lines[0];
    EXPECT_NE(lines[1].find("BC3"), std::string::npos) << lines[1];
    EXPECT_EQ(d.terminate(), 0);
}

}  // namespace
}  // namespace lidar::e2e
