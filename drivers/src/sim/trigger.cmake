# Sources of this area, appended to LIDAR_DRIVERS_SOURCES (paths relative to drivers/).
# The PulseTrigger it derives from (src/trigger/pulse_trigger.cpp) is listed in
# src/gpio/sources.cmake.
list(APPEND LIDAR_DRIVERS_SOURCES
  src/sim/trigger.cpp
)
