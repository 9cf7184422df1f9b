find_package(CLI11 REQUIRED)
add_executable(dishmotion_cli main.cpp subreflector_commands.cpp xy_commands.cpp drives_commands.cpp operations_commands.cpp receivers_commands.cpp service_commands.cpp output.cpp)
set_target_properties(dishmotion_cli PROPERTIES OUTPUT_NAME dishmotion)
find_package(Boost 1.74 REQUIRED)
target_link_libraries(dishmotion_cli PRIVATE dishmotion::dishmotion dishmotion::service CLI11::CLI11 fmt::fmt
                      nlohmann_json::nlohmann_json Boost::headers)
# Asio, inlined in the ctl client, trips GCC 12's -Wnull-dereference (a false positive inside Boost 1.74).
set_source_files_properties(service_commands.cpp PROPERTIES COMPILE_OPTIONS "-Wno-null-dereference")
dishmotion_warnings(dishmotion_cli)
install(TARGETS dishmotion_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
