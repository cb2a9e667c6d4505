# daemon_unit_tests: the daemon's core library (Licel raw data files, state directory) and
# its method registry, built as main() builds it, against proto/API.md.
add_executable(daemon_unit_tests
  licel_file_test.cpp
  persistence_test.cpp
  disk_writer_test.cpp
  methods_test.cpp
)
target_link_libraries(daemon_unit_tests PRIVATE lidar_daemon_core
                      GTest::gmock GTest::gtest_main)
target_compile_definitions(daemon_unit_tests PRIVATE
  LIDAR_PROTO_API_MD="${PROJECT_SOURCE_DIR}/proto/API.md" LIDAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
lidar_set_warnings(daemon_unit_tests)
lidar_discover_tests(daemon_unit_tests DISCOVERY_TIMEOUT 60 LABELS daemon unit)

# daemon_e2e_tests: the real lidar-focusd binary on simulated hardware, through its socket.
add_executable(daemon_e2e_tests
  e2e_test.cpp safety_e2e_test.cpp durability_e2e_test.cpp api_limits_e2e_test.cpp
  align_e2e_test.cpp licel_e2e_test.cpp offline_e2e_test.cpp web_e2e_test.cpp mqtt_e2e_test.cpp
  ../drivers/licel/server_process.cpp)
target_link_libraries(daemon_e2e_tests PRIVATE lidar::proto lidar::formats lidar::version
                      GTest::gtest_main)
# lidar-sim-licel as a child process (tests/drivers/licel/server_process.*).
target_include_directories(daemon_e2e_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/drivers
                           ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_definitions(daemon_e2e_tests PRIVATE
  LIDAR_BIN_DIR="${LIDAR_OUTPUT_DIRECTORY}" LIDAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(daemon_e2e_tests lidar-focusd lidar-sim-licel lidar-model)
lidar_set_warnings(daemon_e2e_tests)
# GCC 12 false positive inside <streambuf> (istreambuf_iterator) after inlining.
target_compile_options(daemon_e2e_tests PRIVATE -Wno-null-dereference)
# The e2e tests that take seconds each (calibrations, timeouts, kill -9, a full disk, a
# stalled loop) are "slow": the fast preset leaves them out, the release and asan suites
# run them.
lidar_discover_tests(daemon_e2e_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300
  LABELS daemon integration
  SLOW Daemon.TheMonitorRunsDitherCyclesAndRaisesADriftAlarm
       Daemon.SigtermMidMoveHaltsTheStageAndSavesStateAndARestartReloadsTheCalibration
       Daemon.AClientLeavingMidCalibrationDoesNotDisturbIt
       Daemon.CalibrationRecoversTheHiddenFocusWithinThreeSigma
       Daemon.CancelArmInhibitNotificationsAndSubscriptionsBehaveAsDocumented
       Daemon.ASlowDiskHoldsUpNeitherTheApiNorTheWatchdog
       Daemon.AFaultMidCalibrationStopsTriggerAndStageAndIsReported
       LicelDaemon.AThreeChannelTwoRecorderStationAcquiresRecordsAndCalibrates
       OfflineCalibration.LidarModelOnTheDaemonsFilesGivesTheDaemonsFit
       Daemon.AStalledEventLoopStopsTheTrainAndLatchesAFault
       Durability.AFullDiskReachesTheClientAndNothingIsLost
       Durability.ACalibrationReportedDoneSurvivesKillNine
       Durability.ACalibrationBeingSavedIsNotFailedByALateInterlock
       Durability.ARealFullFileSystemLosesNothing
       ApiLimits.UnfinishedLinesAndSilentReadOnlySessionsTimeOut
       ApiLimits.WrongTokensAreSlowedAndLockTheAddressOut
       ApiLimits.TcpClientsNeverTakeTheOperatorsPlace
       Align.CentresADecentredAndTiltedReceiverAndRecordsItDurably
       Align.WithOnlyAZAxisReportsTheZScanEstimateAndNoActuator
       Align.ASteeringMirrorCentresTheImageByTurningTheBeam
       Align.ACentringMoveBeyondTheSoftLimitsIsClippedToThemAndReported
       Align.ALateralAxisThatFaultsMidAlignLatchesAFaultThatStopsLaserAndStage
       Align.IsRefusedUntilArmedAndEveryAxisItMovesIsTrustedAndIsCancellable
       Align.WithRealignALateralAlarmOfTheMonitorStartsTheAlignmentByItself
       WebSocket.PushesEachProfileAndTheCalibrationsScanBesideItsFittedModel
       Mqtt.ACalibrationsResultArrivesAsAnEventAndAsRetainedState
       Mqtt.ASilentOrFrozenBrokerNeverDelaysTheApiOrTheLaser
       Mqtt.AWrongPasswordOrAFailedTlsHandshakeIsLoggedAndRetried
       Mqtt.ATlsBrokerIsVerifiedAgainstTheConfiguredCa
       Mqtt.TheBrokersAclKeepsCommandsFromClientsWithoutTheRight
       WebSocket.PushesTheStatusAtMostOnceASecondWhileItChanges)
