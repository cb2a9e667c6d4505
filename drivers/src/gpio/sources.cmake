# Sources of this area, appended to LIDAR_DRIVERS_SOURCES (paths relative to drivers/).
# PulseTrigger under src/trigger/ is the trigger of both the GPIO and the simulated driver.
list(APPEND LIDAR_DRIVERS_SOURCES
  src/trigger/pulse_trigger.cpp
  src/gpio/error.cpp
  src/gpio/libgpiod.cpp
  src/gpio/trigger.cpp
  src/gpio/entry.cpp
)
list(APPEND LIDAR_TRIGGER_ENTRIES gpiod_trigger)
