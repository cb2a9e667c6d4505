#pragma once
// The daemon's method registry, built as main() builds it: an API server and an instrument
// on a configuration (not started: no device is opened, no socket listened on), then
// register_methods. For the tests that compare the methods with proto/API.md
// (tests/daemon/methods_test.cpp) and with lidarctl's commands (tests/lidarctl).
#include <boost/asio/io_context.hpp>
#include <boost/json/object.hpp>
#include <filesystem>
#include <lidar/config/config.hpp>
#include <lidar/proto/registry.hpp>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "api_server.hpp"
#include "instrument.hpp"
#include "methods.hpp"
#include "persistence.hpp"

namespace lidar::daemon::testing {

class DaemonMethods {
  public:
    // `config`: config::default_config() (every device simulated, as --simulate) or a
    // configuration of real hardware. The state directory is created under `state_dir`.
    DaemonMethods(config::Config config, const std::filesystem::path& state_dir)
        : cfg_(std::move(config)) {
        cfg_.state_dir = state_dir.string();
        std::filesystem::create_directories(state_dir);
        store_.emplace(cfg_.state_dir);
        api_ = std::make_unique<ApiServer>(io_, cfg_, methods_);
        instrument_ = std::make_unique<Instrument>(
            cfg_, io_, [](std::string_view, boost::json::object, SessionId) {}, *store_);
        register_methods(methods_, *api_, *instrument_, cfg_);
    }

    [[nodiscard]] const proto::MethodRegistry& methods() const noexcept { return methods_; }
    [[nodiscard]] bool simulated() const noexcept { return instrument_->simulated(); }

  private:
    boost::asio::io_context io_;
    config::Config cfg_;
    std::optional<StateStore> store_;
    proto::MethodRegistry methods_;
    std::unique_ptr<ApiServer> api_;
    std::unique_ptr<Instrument> instrument_;
};

}  // namespace lidar::daemon::testing
