# Sources of this area, appended to LIDAR_DRIVERS_SOURCES (paths relative to drivers/).
# The pulse engine under src/trigger/ is shared by the GPIO and the simulated trigger.
list(APPEND LIDAR_DRIVERS_SOURCES
  src/trigger/pulse_engine.cpp
  src/gpio/error.cpp
  src/gpio/libgpiod.cpp
  src/gpio/trigger.cpp
  src/gpio/entry.cpp
)
list(APPEND LIDAR_TRIGGER_ENTRIES gpiod_trigger)
