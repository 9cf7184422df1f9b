find_package(CLI11 REQUIRED)
add_executable(dishmotion_cli main.cpp subreflector_commands.cpp xy_commands.cpp drives_commands.cpp operations_commands.cpp receivers_commands.cpp output.cpp)
set_target_properties(dishmotion_cli PROPERTIES OUTPUT_NAME dishmotion)
target_link_libraries(dishmotion_cli PRIVATE dishmotion::dishmotion dishmotion::service CLI11::CLI11 fmt::fmt
                      nlohmann_json::nlohmann_json)
# The service's client (`ctl`, `telemetry export`), with dishmotiond.
if(DISHMOTION_BUILD_DAEMON)
  target_sources(dishmotion_cli PRIVATE service_commands.cpp)
  target_link_libraries(dishmotion_cli PRIVATE dishmotion_api_client)  # daemon/CMakeLists.txt
  target_compile_definitions(dishmotion_cli PRIVATE DISHMOTION_WITH_SERVICE_CLIENT=1)
endif()
dishmotion_warnings(dishmotion_cli)
install(TARGETS dishmotion_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
