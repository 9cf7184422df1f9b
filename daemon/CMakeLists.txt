# dishmotiond, the positioner service (docs/service.md). Boost.Beast/Asio from Debian's libboost-dev.
find_package(Boost 1.74 REQUIRED)
find_package(CLI11 REQUIRED)
# The Medicina MSCU's Modbus TCP server: Debian's libmodbus-dev.
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus)
add_executable(dishmotiond dishmotiond.cpp fronts.cpp)
target_link_libraries(dishmotiond PRIVATE dishmotion::service Boost::headers CLI11::CLI11 fmt::fmt
                      tomlplusplus::tomlplusplus PkgConfig::MODBUS)
dishmotion_warnings(dishmotiond)
install(TARGETS dishmotiond RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${PROJECT_SOURCE_DIR}/packaging/dishmotiond.service DESTINATION ${CMAKE_INSTALL_DATADIR}/dishmotion/systemd)
# Asio and Beast, inlined here, trip GCC 12's -Wnull-dereference and (under the sanitizers)
# -Wmaybe-uninitialized: false positives inside Boost 1.74.
target_compile_options(dishmotiond PRIVATE -Wno-null-dereference -Wno-maybe-uninitialized)


# indi_dishmotion: the INDI telescope driver for an XY mount served by dishmotiond (docs/protocols.md), a client
# of its HTTP API. Debian's libindi-dev 1.9 (libindidriver provides main()) and libnova-dev.
find_package(Threads REQUIRED)
find_library(INDI_DRIVER_LIBRARY indidriver)
find_library(NOVA_LIBRARY nova)
find_path(INDI_INCLUDE_DIR libindi/inditelescope.h)
if(INDI_DRIVER_LIBRARY AND NOVA_LIBRARY AND INDI_INCLUDE_DIR)
  add_executable(indi_dishmotion indi_dishmotion.cpp)
  target_include_directories(indi_dishmotion SYSTEM PRIVATE ${INDI_INCLUDE_DIR}/libindi)
  target_link_libraries(indi_dishmotion PRIVATE ${INDI_DRIVER_LIBRARY} ${NOVA_LIBRARY} Boost::headers
                        nlohmann_json::nlohmann_json Threads::Threads)
  dishmotion_warnings(indi_dishmotion)
  target_compile_options(indi_dishmotion PRIVATE -Wno-null-dereference -Wno-maybe-uninitialized)  # Asio, as above
  install(TARGETS indi_dishmotion RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
else()
  message(WARNING "libindi-dev or libnova-dev not found: indi_dishmotion is not built (scripts/setup.sh installs them)")
endif()
