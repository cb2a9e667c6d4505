# Sources of this area, appended to LIDAR_DRIVERS_SOURCES (paths relative to drivers/).
list(APPEND LIDAR_DRIVERS_SOURCES src/modbus/context.cpp src/modbus/presets.cpp src/modbus/stage.cpp
  src/modbus/entry.cpp)
list(APPEND LIDAR_STAGE_ENTRIES modbus_stage)
