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

