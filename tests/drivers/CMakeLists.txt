# drivers_tests: one GoogleTest executable for lidar::drivers. Each area lists its test
# sources in a fragment. Integration tests start the simulator servers from build/bin
# (their paths arrive as compile definitions) and talk to them over loopback TCP and
# pseudo-terminals.
set(LIDAR_DRIVERS_TEST_SOURCES)
include(core.cmake)
include(modbus.cmake)
include(usb.cmake)
include(gpio.cmake)
include(licel.cmake)
include(sim_stage.cmake)
include(sim_trigger.cmake)
include(sim_digitizer.cmake)

add_executable(drivers_tests ${LIDAR_DRIVERS_TEST_SOURCES})
# Tests may reach private headers of the drivers (scripted transports, codecs).
target_include_directories(drivers_tests PRIVATE ${PROJECT_SOURCE_DIR}/drivers/src
                                                 ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(drivers_tests PRIVATE lidar::drivers lidar::drivers_sim GTest::gmock GTest::gtest_main
                      PkgConfig::LIBMODBUS PkgConfig::LIBUSB PkgConfig::LIBGPIOD Boost::headers)
target_compile_definitions(drivers_tests PRIVATE
  LIDAR_BIN_DIR="${LIDAR_OUTPUT_DIRECTORY}"
  LIDAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
lidar_set_warnings(drivers_tests)
# The integration tests run the simulator servers: build them with the tests.
add_dependencies(drivers_tests lidar-sim-stage lidar-sim-licel)
# Tiers (tests/CMakeLists.txt): the suites below run in the process (scripted transports,
# fake chips, the simulated drivers); every other suite starts a simulator server, socat or
# pymodbus, or opens the machine's GPIO and USB devices, and is an integration test. A new
# suite is an integration test until it is listed here.
set(LIDAR_DRIVERS_UNIT_SUITES
  DriverErrors ModbusEncoding ModbusRegisterMap UsbErrorCategory TicVariables TicProtocol
  UsbScriptedTransport TicAxisTest TicSettingsValidation GpioTriggerSettings GpioTrigger
  GpioPulseEngine LicelProtocol FocusStage SimStageMechanism FocusStageReview SimInstrument
  SimTriggerSettings SimTrigger SimTriggerSafety SimDigitizer SimTriggerFaultKinds/SimTriggerFaults)
list(TRANSFORM LIDAR_DRIVERS_UNIT_SUITES APPEND ".*")
list(JOIN LIDAR_DRIVERS_UNIT_SUITES ":" lidar_drivers_unit_filter)
lidar_discover_tests(drivers_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "${lidar_drivers_unit_filter}"
                     LABELS drivers unit)
# The integration tests that take seconds (Modbus over a pty, every preset over TCP, answer
# timeouts) are also "slow", which the fast preset leaves out.
lidar_discover_tests(drivers_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "-${lidar_drivers_unit_filter}"
                     LABELS drivers integration
                     SLOW ModbusRtu.* Presets/ModbusPresetOverTcp.*
                          ModbusFaults.SlowAnswersTimeOutThenTheLinkIsDeclaredLostAndRecovers)
