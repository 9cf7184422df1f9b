cmake_minimum_required(VERSION 3.25)

file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/VERSION" DISHMOTION_VERSION LIMIT_COUNT 1)
project(dishmotion VERSION ${DISHMOTION_VERSION}
        DESCRIPTION "Positioning of actuator-driven radio-telescope mechanisms: subreflectors, primary-focus receivers, XY mounts"
        LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DISHMOTION_WERROR "Treat compiler warnings as errors (CI)" OFF)
option(DISHMOTION_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DISHMOTION_BUILD_TESTS "Build the tests" ON)
option(DISHMOTION_BUILD_BENCHMARKS "Build the benchmarks" ON)
option(DISHMOTION_BUILD_CLI "Build the dishmotion command-line tool" ON)
option(DISHMOTION_BUILD_PYTHON "Build the Python module (pybind11); not under the sanitizers" ON)
option(DISHMOTION_BUILD_DAEMON "Build dishmotiond and the CLI's service client (Boost.Beast)" ON)
option(DISHMOTION_FUZZ "Build the libFuzzer targets of the parsers (clang) instead of the tools and tests" OFF)
option(DISHMOTION_QUICK_TEST_BUILD
       "Compile the tests and benchmarks at -O1 (CI: half the compile time; the library and tools keep the build type's flags)" OFF)

include(GNUInstallDirs)
include(cmake/Warnings.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

if(DISHMOTION_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

if(DISHMOTION_FUZZ)
  # Everything instrumented for libFuzzer, ASan and UBSan, and the fuzz targets built beside the rest (with
  # DISHMOTION_SANITIZE the tests too: CI builds the library once for both; scripts/fuzz.sh alone turns the
  # tools and tests off).
  if(NOT DISHMOTION_SANITIZE)
    add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
    add_link_options(-fsanitize=address,undefined)
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
  set(DISHMOTION_BUILD_PYTHON OFF)
endif()

add_subdirectory(src)
if(DISHMOTION_FUZZ)
  add_subdirectory(fuzz)
endif()
if(DISHMOTION_BUILD_CLI)
  add_subdirectory(cli)
  if(DISHMOTION_BUILD_DAEMON)
    add_subdirectory(daemon)
  endif()
endif()
if(DISHMOTION_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  # The layer order (scripts/check_layers.py, the one place it is written) and a test that the check can fail.
  find_program(DISHMOTION_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  add_test(NAME layers COMMAND ${DISHMOTION_PYTHON3} ${PROJECT_SOURCE_DIR}/scripts/check_layers.py ${PROJECT_SOURCE_DIR})
  add_test(NAME layers_check_catches_violations
           COMMAND ${DISHMOTION_PYTHON3} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/scripts/test_check_layers.py)
endif()
if(DISHMOTION_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(DISHMOTION_BUILD_PYTHON AND NOT DISHMOTION_SANITIZE)
  add_subdirectory(python)
  # The service end to end: a real dishmotiond over its HTTP API (tests/service), checked with the Python module.
  if(DISHMOTION_BUILD_TESTS AND TARGET dishmotiond)
    add_test(NAME service_tests
             COMMAND ${DISHMOTION_PYTHON3} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/service)
    set_tests_properties(service_tests PROPERTIES TIMEOUT 900 ENVIRONMENT
      "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DISHMOTIOND=$<TARGET_FILE:dishmotiond>;DISHMOTION_CLI=$<TARGET_FILE:dishmotion_cli>;DISHMOTION_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
    # The protocol fronts with the real clients (rotctl, rotctld, pymodbus, mbpoll, indiserver): docs/protocols.md.
    add_test(NAME protocol_tests
             COMMAND ${DISHMOTION_PYTHON3} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/protocols)
    set_tests_properties(protocol_tests PROPERTIES TIMEOUT 900 ENVIRONMENT
      "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DISHMOTIOND=$<TARGET_FILE:dishmotiond>;DISHMOTION_CLI=$<TARGET_FILE:dishmotion_cli>;DISHMOTION_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
    # The drives through LinuxCNC's HAL (docs/hardware.md): a HAL session on the simulated plant, halcmd. One
    # HAL per machine: alone (RESOURCE_LOCK).
    find_program(DISHMOTION_HALCMD halcmd)
    if(DISHMOTION_HAVE_HAL AND DISHMOTION_HALCMD)
      add_test(NAME hal_tests
               COMMAND ${DISHMOTION_PYTHON3} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/hal)
      # RUN_SERIAL: alone, so that HAL's servo thread (not real time here) and the service's loop are not
      # starved by the other tests on a 2-core machine (the simulated plant stalls, then misses its demand).
      set_tests_properties(hal_tests PROPERTIES TIMEOUT 900 RESOURCE_LOCK hal RUN_SERIAL TRUE ENVIRONMENT
        "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DISHMOTIOND=$<TARGET_FILE:dishmotiond>;DISHMOTION_CLI=$<TARGET_FILE:dishmotion_cli>;DISHMOTION_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
    else()
      message(WARNING "LinuxCNC's HAL (linuxcnc-uspace, linuxcnc-uspace-dev) not found: hal_tests not run (scripts/setup.sh installs it)")
    endif()
    # The operator's page in headless Chromium (Selenium, chromium-driver): docs/service.md.
    add_test(NAME page_tests
             COMMAND ${DISHMOTION_PYTHON3} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/page)
    set_tests_properties(page_tests PROPERTIES TIMEOUT 900 ENVIRONMENT
      "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DISHMOTIOND=$<TARGET_FILE:dishmotiond>;DISHMOTION_CLI=$<TARGET_FILE:dishmotion_cli>;DISHMOTION_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
    # The Tango device server with PyTango (python3-tango): docs/tango.md.
    if(TARGET DishmotionDS)
      add_test(NAME tango_tests
               COMMAND ${DISHMOTION_PYTHON3} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/tango)
      set_tests_properties(tango_tests PROPERTIES TIMEOUT 900 ENVIRONMENT
        "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DISHMOTIOND=$<TARGET_FILE:dishmotiond>;DISHMOTION_DS=$<TARGET_FILE:DishmotionDS>;DISHMOTION_CLI=$<TARGET_FILE:dishmotion_cli>;DISHMOTION_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
    endif()
  endif()
endif()

# ---- install and export the CMake package --------------------------------------------------------
include(CMakePackageConfigHelpers)
install(DIRECTORY include/dishmotion DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/generated/include/dishmotion/version.hpp
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/dishmotion)
install(DIRECTORY presets/ DESTINATION ${CMAKE_INSTALL_DATADIR}/dishmotion/presets)
install(DIRECTORY packaging/hal/ DESTINATION ${CMAKE_INSTALL_DATADIR}/dishmotion/hal)
install(PROGRAMS scripts/hal-sim.sh DESTINATION ${CMAKE_INSTALL_DATADIR}/dishmotion/hal)
install(TARGETS dishmotion EXPORT dishmotionTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT dishmotionTargets NAMESPACE dishmotion::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dishmotion)
configure_package_config_file(cmake/dishmotionConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/dishmotionConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dishmotion)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/dishmotionConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/dishmotionConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/dishmotionConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dishmotion)
