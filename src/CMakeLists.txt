find_package(PkgConfig REQUIRED)
pkg_check_modules(ERFA REQUIRED IMPORTED_TARGET erfa)

# The dishmotion library. Folders follow the concepts: core (units, errors, rotations), subreflector
# (kinematics of the mirror), config (reading configuration files), presets (built-in configurations).

set(generated ${PROJECT_BINARY_DIR}/generated)
configure_file(${PROJECT_SOURCE_DIR}/cmake/version.hpp.in ${generated}/include/dishmotion/version.hpp @ONLY)

# Presets embedded in the binary: regenerated whenever the .toml changes.
set(embedded_sources)
function(dishmotion_embed input name)
  set(output ${generated}/src/embedded_${name}.cpp)
  add_custom_command(OUTPUT ${output}
    COMMAND ${CMAKE_COMMAND} -DINPUT=${input} -DOUTPUT=${output} -DNAME=${name}
            -DNAMESPACE=dishmotion::presets::embedded -P ${PROJECT_SOURCE_DIR}/cmake/embed.cmake
    DEPENDS ${input} ${PROJECT_SOURCE_DIR}/cmake/embed.cmake
    COMMENT "Embedding ${input}")
  set(embedded_sources ${embedded_sources} ${output} PARENT_SCOPE)
endfunction()
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/medicina-subreflector.toml medicina_subreflector)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/examples/hexapod.toml hexapod_example)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/rpa-xy-mount.toml rpa_xy_mount)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/sites.toml sites)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/medicina-drives.toml medicina_drives)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/motor-catalog.toml motor_catalog)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/medicina-receivers.toml medicina_receivers)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/medicina-positioner.toml medicina_positioner)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/rpa-positioner.toml rpa_positioner)
dishmotion_embed(${PROJECT_SOURCE_DIR}/presets/rpa-drives.toml rpa_drives)

add_library(dishmotion
  core/error.cpp
  core/range.cpp
  core/vector_trig.cpp
  core/rotation.cpp
  core/text_file.cpp
  core/text.cpp
  subreflector/linear_model.cpp
  subreflector/mechanism.cpp
  subreflector/pivot.cpp
  subreflector/arc.cpp
  subreflector/subreflector.cpp
  subreflector/feed_table.cpp
  subreflector/figures.cpp
  subreflector/elevation_tracking.cpp
  sky/time.cpp
  sky/observer.cpp
  xy/actuator_triangle.cpp
  xy/xy_mount.cpp
  xy/sky_map.cpp
  xy/track.cpp
  motion/profile.cpp
  motion/track_follower.cpp
  motion/pose_move.cpp
  motion/retarget.cpp
  drives/drive_set.cpp
  drives/simulation.cpp
  drives/friction.cpp
  drives/drivetrain.cpp
  drives/cycle.cpp
  drives/thermal.cpp
  drives/checks.cpp
  drives/selection.cpp
  drives/profile.cpp
  config/subreflector_config.cpp
  config/xy_config.cpp
  config/drives_config.cpp
  config/receivers_config.cpp
  config/positioner_config.cpp
  config/service_config.cpp
  operations/positioner.cpp
  operations/plans.cpp
  operations/safety.cpp
  presets/presets.cpp
  ${embedded_sources})
add_library(dishmotion::dishmotion ALIAS dishmotion)
# Retarget's lanes (motion/retarget.cpp explains): loops with square roots and selects that GCC vectorises
# only when a square root need not set errno nor a select keep floating-point exceptions, and only when
# if-conversion may merge the many paths of the closed forms' checks into one (the default is 4).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(motion/retarget.cpp PROPERTIES COMPILE_OPTIONS
    "-fno-math-errno;-fno-trapping-math;--param=max-tree-if-conversion-phi-args=64")
elseif(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  set_source_files_properties(motion/retarget.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
endif()
# Only the vector sin/cos loops (core/vector_trig.cpp explains); GCC uses glibc's libmvec there.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(core/vector_trig.cpp PROPERTIES COMPILE_OPTIONS "-ffast-math;-fopenmp-simd")
endif()
target_include_directories(dishmotion PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${generated}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(dishmotion PUBLIC cxx_std_20)
target_link_libraries(dishmotion PUBLIC Eigen3::Eigen PRIVATE fmt::fmt tomlplusplus::tomlplusplus PkgConfig::ERFA)
set_target_properties(dishmotion PROPERTIES POSITION_INDEPENDENT_CODE ON)
dishmotion_warnings(dishmotion)

# The positioner service (service.md): the control loop, simulated drives, the command layer and the record.
# Its own library, so that the kinematics library needs neither SQLite nor threads (the fuzz targets of the
# service's parsers use it too).
find_package(SQLite3 REQUIRED)
find_package(Threads REQUIRED)
add_library(dishmotion_service STATIC
  service/drive.cpp
  service/hardware.cpp
  service/commands.cpp
  service/controller.cpp
  service/controller_commands.cpp
  service/controller_plans.cpp
  service/record.cpp
  service/background.cpp
  service/service.cpp
  service/rotctld.cpp
  service/mscu.cpp
  service/api.cpp)
add_library(dishmotion::service ALIAS dishmotion_service)
target_link_libraries(dishmotion_service PUBLIC dishmotion Threads::Threads nlohmann_json::nlohmann_json
                      PRIVATE fmt::fmt SQLite::SQLite3 tomlplusplus::tomlplusplus)
set_target_properties(dishmotion_service PROPERTIES POSITION_INDEPENDENT_CODE ON)
dishmotion_warnings(dishmotion_service)

# The drives through LinuxCNC's HAL (docs/hardware.md): a userspace HAL component. Built with HAL when
# Debian's linuxcnc-uspace-dev is installed (hal.h, liblinuxcnchal); without it the library still builds and
# make_hal_hardware says how to get it. The HAL file generator needs no HAL.
find_path(HAL_INCLUDE_DIR hal.h PATH_SUFFIXES linuxcnc)
find_library(HAL_LIBRARY linuxcnchal)
add_library(dishmotion_hal STATIC hal/hal_hardware.cpp hal/sim_file.cpp)
add_library(dishmotion::hal ALIAS dishmotion_hal)
target_link_libraries(dishmotion_hal PUBLIC dishmotion_service PRIVATE fmt::fmt)
set_target_properties(dishmotion_hal PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(HAL_INCLUDE_DIR AND HAL_LIBRARY)
  target_include_directories(dishmotion_hal SYSTEM PRIVATE ${HAL_INCLUDE_DIR})
  target_compile_definitions(dishmotion_hal PRIVATE DISHMOTION_HAVE_HAL=1)
  target_link_libraries(dishmotion_hal PRIVATE ${HAL_LIBRARY})
  set(DISHMOTION_HAVE_HAL ON PARENT_SCOPE)
  message(STATUS "LinuxCNC HAL: ${HAL_LIBRARY} (dishmotiond --drives hal)")
else()
  target_compile_definitions(dishmotion_hal PRIVATE DISHMOTION_HAVE_HAL=0)
  set(DISHMOTION_HAVE_HAL OFF PARENT_SCOPE)
  message(STATUS "LinuxCNC HAL not found: dishmotiond --drives hal is not available (scripts/setup.sh installs it)")
endif()
dishmotion_warnings(dishmotion_hal)
