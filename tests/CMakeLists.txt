find_package(GTest REQUIRED)
include(GoogleTest)

# Seeded random tests: the count of random cases is a run-time argument (DISHMOTION_RANDOM_CASES), so that
# CI can run them by the million; the default is what the issue asks for (100 000).
set(DISHMOTION_RANDOM_CASES 100000 CACHE STRING "Random cases per seeded round-trip test")

add_executable(dishmotion_tests
  test_linear_model.cpp
  test_exact_model.cpp
  test_figures.cpp
  test_limits.cpp
  test_config.cpp
  test_xy_mount.cpp
  test_sky.cpp
  test_xy_track.cpp
  test_drives.cpp
  test_motion.cpp
  test_retarget.cpp
  test_retarget_reference.cpp
  test_service.cpp
  test_commands.cpp
  test_api.cpp
  test_safety.cpp
  test_hardware.cpp
  test_text.cpp
  test_protocols.cpp
  test_elevation_tracking.cpp
  test_drive_simulation.cpp
  test_operations.cpp)
find_package(SQLite3 REQUIRED)
target_link_libraries(dishmotion_tests PRIVATE dishmotion::dishmotion dishmotion::service GTest::gtest_main fmt::fmt
                      SQLite::SQLite3 nlohmann_json::nlohmann_json)
target_compile_definitions(dishmotion_tests PRIVATE
  DISHMOTION_RANDOM_CASES=${DISHMOTION_RANDOM_CASES}
  DISHMOTION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The planner against its independent reference: a million single-axis problems, a tenth under the
# sanitizers (the same code paths, several times slower there).
if(DISHMOTION_SANITIZE)
  target_compile_definitions(dishmotion_tests PRIVATE DISHMOTION_REFERENCE_CASES=100000)
endif()
dishmotion_warnings(dishmotion_tests)
gtest_discover_tests(dishmotion_tests DISCOVERY_TIMEOUT 60)

# Its own executable: it replaces the global operator new to count allocations. Not under the sanitizers,
# which replace operator new themselves.
if(NOT DISHMOTION_SANITIZE)
  add_executable(dishmotion_alloc_tests test_no_allocation.cpp)
  target_link_libraries(dishmotion_alloc_tests PRIVATE dishmotion::dishmotion dishmotion::service dishmotion::hal
                        GTest::gtest_main)
  dishmotion_warnings(dishmotion_alloc_tests)
  # The replacement new/delete pair malloc/free on purpose.
  target_compile_options(dishmotion_alloc_tests PRIVATE -Wno-mismatched-new-delete)
  gtest_discover_tests(dishmotion_alloc_tests DISCOVERY_TIMEOUT 60)
endif()

if(TARGET dishmotion_cli)
  find_package(nlohmann_json 3 REQUIRED)
  add_executable(dishmotion_cli_tests test_cli.cpp)
  target_link_libraries(dishmotion_cli_tests PRIVATE GTest::gtest_main nlohmann_json::nlohmann_json fmt::fmt)
  target_compile_definitions(dishmotion_cli_tests PRIVATE
    DISHMOTION_CLI="$<TARGET_FILE:dishmotion_cli>"
    DISHMOTION_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(dishmotion_cli_tests dishmotion_cli)
  dishmotion_warnings(dishmotion_cli_tests)
  gtest_discover_tests(dishmotion_cli_tests DISCOVERY_TIMEOUT 60)
endif()

# CI compiles these at -O1 (DISHMOTION_QUICK_TEST_BUILD): the code under test keeps its own flags.
if(DISHMOTION_QUICK_TEST_BUILD)
  target_compile_options(dishmotion_tests PRIVATE -O1)
  # But the reference's million problems at -O2 (73 s at -O1, a small file to compile).
  set_source_files_properties(test_retarget_reference.cpp PROPERTIES COMPILE_OPTIONS "-O2")
  if(TARGET dishmotion_alloc_tests)
    target_compile_options(dishmotion_alloc_tests PRIVATE -O1)
  endif()
  if(TARGET dishmotion_cli_tests)
    target_compile_options(dishmotion_cli_tests PRIVATE -O1)
  endif()
endif()
