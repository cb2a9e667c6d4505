# The documentation a deployment reads, installed in <docdir> (/usr/share/doc/lidar-focus
# for the package): the unit's Documentation= and the man pages name DEPLOYMENT.md and
# API.md there. Figures and images stay in the source tree.
file(GLOB LIDAR_DOCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.md)
install(FILES ${LIDAR_DOCS} ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/proto/API.md
  DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES ${PROJECT_SOURCE_DIR}/config/README.md
  DESTINATION ${CMAKE_INSTALL_DOCDIR} RENAME CONFIGURATION.md)
