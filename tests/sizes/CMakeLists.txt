# tree.sizes: no source file over 800 lines and no function over 120 lines outside tests,
# unless the file says why in one line (scripts/check-sizes.py, docs/ARCHITECTURE.md).
add_test(NAME tree.sizes
  COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check-sizes.py ${PROJECT_SOURCE_DIR})
set_tests_properties(tree.sizes PROPERTIES LABELS "sizes;unit" TIMEOUT 60)
