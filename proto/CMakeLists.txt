# lidar::proto - the socket API of lidar-focusd: JSON-RPC 2.0 messages, one per line
# (codec, typed parameter access, line framer), the notification table that API.md documents
# and the method registry that the daemon binds its methods in and dispatches from.
# Boost.JSON is used header-only; its implementation is compiled once, in src/json_impl.cpp,
# and every target that links lidar::proto uses that copy.
add_library(lidar_proto
  src/json_impl.cpp
  src/json_text.cpp
  src/message.cpp
  src/params.cpp
  src/registry.cpp
  src/framer.cpp
)
add_library(lidar::proto ALIAS lidar_proto)
target_include_directories(lidar_proto
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_features(lidar_proto PUBLIC cxx_std_20)
# boost::json::value is part of the public API (message.hpp, params.hpp, registry.hpp), and
# so is core::Result (result.hpp).
target_link_libraries(lidar_proto PUBLIC lidar::core Boost::headers)
lidar_set_warnings(lidar_proto)
