# vocabulary.glossary: the options of lidar-model and lidarctl (from their --help), the keys
# of the configuration files and the fields of proto/API.md against docs/GLOSSARY.md: every
# quantity named there, each unit matching its name's suffix (check_glossary.py).
add_test(NAME vocabulary.glossary
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_glossary.py
          ${PROJECT_SOURCE_DIR} $<TARGET_FILE:lidar-model> $<TARGET_FILE:lidarctl>)
set_tests_properties(vocabulary.glossary PROPERTIES LABELS "vocabulary;unit" TIMEOUT 60)
