# The simulation back-end (lidar_drivers_sim; paths relative to drivers/). The trigger is a
# PulseTrigger of lidar_drivers (src/trigger/pulse_trigger.cpp) over simulated lines.
list(APPEND LIDAR_DRIVERS_SIM_SOURCES
  src/sim/stage.cpp
  src/sim/trigger.cpp
  src/sim/digitizer.cpp
  src/sim/backend.cpp
  src/sim/entry.cpp
)
list(APPEND LIDAR_BACKEND_ENTRIES sim_backend)
list(APPEND LIDAR_STAGE_ENTRIES sim_stage)
list(APPEND LIDAR_TRIGGER_ENTRIES sim_trigger)
list(APPEND LIDAR_DIGITIZER_ENTRIES sim_digitizer)
