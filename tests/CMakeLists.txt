find_package(GTest REQUIRED)
include(GoogleTest)
find_package(Python3 REQUIRED COMPONENTS Interpreter)

# Test tiers: every test carries exactly one of the labels
#   unit         in-process (no daemon, no subprocess, no socket to another program),
#   integration  spawns programs, uses sockets or pseudo-terminals, end-to-end daemon tests,
#   acceptance   long soak and validation runs,
# besides its component label (and "validation", "slow" where they apply). tests.tiers
# fails on a test without exactly one tier. The fast test preset (CMakePresets.json) runs
# everything but acceptance, validation and slow.

# lidar_discover_tests(TARGET ... LABELS l1 l2 ...): gtest_discover_tests with labels. The
# GoogleTest module passes its PROPERTIES through a list expansion that splits "a;b", so a
# discovered test cannot get two labels that way (and its TEST_LIST leaves out names with
# brackets). Instead a ctest include file, read after the module's own, gives the labels to
# every test that the module's generated file adds (add_test([=[NAME]=] ...)); tests.tiers
# fails should a test be left without them. SLOW names the tests (GoogleTest patterns, among
# those TEST_FILTER selects) that also get the label "slow", which the fast preset leaves
# out: those that take seconds each.
function(lidar_discover_tests target)
  cmake_parse_arguments(arg "" "TEST_FILTER" "LABELS;SLOW" ${ARGN})
  if(arg_SLOW)
    list(JOIN arg_SLOW ":" slow)
    # The others: TEST_FILTER's selection less the slow ones ("POSITIVE-NEGATIVE").
    if(NOT arg_TEST_FILTER)
      set(rest "-${slow}")
    elseif(arg_TEST_FILTER MATCHES "-")
      set(rest "${arg_TEST_FILTER}:${slow}")
    else()
      set(rest "${arg_TEST_FILTER}-${slow}")
    endif()
    lidar_discover_tests(${target} ${arg_UNPARSED_ARGUMENTS} TEST_FILTER "${slow}"
                         LABELS ${arg_LABELS} slow)
    lidar_discover_tests(${target} ${arg_UNPARSED_ARGUMENTS} TEST_FILTER "${rest}"
                         LABELS ${arg_LABELS})
    return()
  endif()
  if(arg_TEST_FILTER)
    list(APPEND arg_UNPARSED_ARGUMENTS TEST_FILTER "${arg_TEST_FILTER}")
  endif()
  gtest_discover_tests(${target} ${arg_UNPARSED_ARGUMENTS})
  get_property(counter TARGET ${target} PROPERTY CTEST_DISCOVERED_TEST_COUNTER)
  set(tests_file "${CMAKE_CURRENT_BINARY_DIR}/${target}[${counter}]_tests.cmake")
  set(file "${CMAKE_CURRENT_BINARY_DIR}/${target}[${counter}]_labels.cmake")
  file(WRITE "${file}" "set(_lidar_file [==[${tests_file}]==])
if(EXISTS \"\${_lidar_file}\")
  file(READ \"\${_lidar_file}\" _lidar_text)
  foreach(_lidar_i RANGE 100000)
    string(FIND \"\${_lidar_text}\" \"add_test([=[\" _lidar_at)
    if(_lidar_at EQUAL -1)
      break()
    endif()
    math(EXPR _lidar_at \"\${_lidar_at} + 12\")
    string(SUBSTRING \"\${_lidar_text}\" \${_lidar_at} -1 _lidar_text)
    string(FIND \"\${_lidar_text}\" \"]=]\" _lidar_end)
    string(SUBSTRING \"\${_lidar_text}\" 0 \${_lidar_end} _lidar_name)
    set_tests_properties(\"\${_lidar_name}\" PROPERTIES LABELS \"${arg_LABELS}\")
  endforeach()
endif()
")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${file}")
endfunction()

# One executable per component, linked against that component's target.
add_executable(model_tests
  model/parameters_test.cpp
  model/geometry_test.cpp
  model/design_test.cpp
  model/exact_test.cpp
  model/grid_test.cpp
  model/hard_cases_test.cpp
  model/blur_test.cpp
  model/monte_carlo_test.cpp
  model/atmosphere_test.cpp
  model/signal_test.cpp
  model/gate_kernel_test.cpp
  model/focus_test.cpp
  model/plan_test.cpp
  model/lateral_test.cpp
  model/monitor_test.cpp
  model/options_test.cpp
)
# geometry_test reaches the model's private geometry header (templated plane geometry).
target_include_directories(model_tests PRIVATE ${PROJECT_SOURCE_DIR}/model/src)
target_link_libraries(model_tests PRIVATE lidar::model GTest::gtest_main)
lidar_set_warnings(model_tests)
lidar_discover_tests(model_tests DISCOVERY_TIMEOUT 60 LABELS model unit
  SLOW Exact.MeetsEveryRequestedToleranceWithAnHonestEstimate
       DenseGrid.EveryAltitudeIsWithinItsEstimateAndTheTolerance
       Focus.MisalignedTruthIsFlaggedOrCoveredBySigma)

add_subdirectory(core)
add_subdirectory(tools)
add_subdirectory(drivers)
add_subdirectory(config)
add_subdirectory(formats)
add_subdirectory(proto)
add_subdirectory(lidarctl)
add_subdirectory(completion)
add_subdirectory(manpages)
add_subdirectory(mqtt)
add_subdirectory(systemd)
add_subdirectory(packaging)
add_subdirectory(vocabulary)
add_subdirectory(tiers)
add_subdirectory(sizes)

# The focus estimator's acceptance on seeded simulations (docs/CALIBRATION.md): a program
# that prints its tables and fails when a criterion does not hold.
add_executable(focus_validation validation/focus_validation.cpp)
find_package(Threads REQUIRED)
target_link_libraries(focus_validation PRIVATE lidar::model Threads::Threads)
lidar_set_warnings(focus_validation)
add_test(NAME focus.validation COMMAND focus_validation)
set_tests_properties(focus.validation PROPERTIES LABELS "acceptance;validation" TIMEOUT 1200)
# Lateral alignment's acceptance (docs/CALIBRATION.md, "Lateral alignment").
add_executable(align_validation validation/align_validation.cpp)
target_link_libraries(align_validation PRIVATE lidar::model Threads::Threads)
lidar_set_warnings(align_validation)
add_test(NAME align.validation COMMAND align_validation)
set_tests_properties(align.validation PROPERTIES LABELS "acceptance;validation" TIMEOUT 1200)
add_subdirectory(daemon)

# The web page in a real browser (tests/web/page_test.mjs): Debian's Chromium driven by
# playwright-core from web/node_modules, against the real daemon. It skips (exit 77) with its
# reason where Chromium or the npm packages are absent; scripts/install-deps.sh installs both.
find_program(LIDAR_NODE node)
if(LIDAR_NODE)
  add_test(NAME web.browser
    COMMAND ${LIDAR_NODE} ${PROJECT_SOURCE_DIR}/tests/web/page_test.mjs
            --bin-dir ${LIDAR_OUTPUT_DIRECTORY} --work-dir ${CMAKE_CURRENT_BINARY_DIR}/web-browser)
else()
  add_test(NAME web.browser COMMAND sh -c "echo 'skipped: node (Node.js) is not installed'; exit 77")
endif()
set_tests_properties(web.browser PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 400
                     LABELS "web;integration;slow")
add_subdirectory(fuzz)
