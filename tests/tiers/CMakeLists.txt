# tests.tiers: every test of this build tree has exactly one of the tier labels unit,
# integration, acceptance (tests/CMakeLists.txt); check_tiers.py lists those that do not.
add_test(NAME tests.tiers
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_tiers.py
          ${CMAKE_CTEST_COMMAND} ${CMAKE_BINARY_DIR})
set_tests_properties(tests.tiers PROPERTIES LABELS "tiers;unit" TIMEOUT 60)
