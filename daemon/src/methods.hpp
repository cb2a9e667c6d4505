#pragma once
// The methods of lidar-focusd (proto/API.md, "Methods"): each one declared once, with who
// may call it, how it completes, its summary and its typed parameters, and bound to the
// member function of the server or the instrument that does its work. main() fills the
// server's registry with register_methods; tests/daemon compares that registry with API.md,
// tests/lidarctl with lidarctl's commands. docs/ARCHITECTURE.md: adding a method.
#include <lidar/config/config.hpp>
#include <lidar/proto/registry.hpp>

#include "api_server.hpp"
#include "instrument.hpp"

namespace lidar::daemon {

// Adds every method lidar-focusd serves to `registry`, in API.md's order, bound to `server`
// (the session methods), `instrument` and `config` (config.get), then the methods of the
// instrument's back-ends (a simulator's sim.control). All three must outlive the registry's use. Throws
// std::logic_error when a method is in the registry already.
void register_methods(proto::MethodRegistry& registry, ApiServer& server, Instrument& instrument,
                      const config::Config& config);

}  // namespace lidar::daemon
