# dishmotiond, the positioner service (docs/service.md). Boost.Beast/Asio from Debian's libboost-dev.
find_package(Boost 1.74 REQUIRED)
find_package(CLI11 REQUIRED)
# The Medicina MSCU's Modbus TCP server: Debian's libmodbus-dev.
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus)
# The operator's page (docs/service.md, "The operator's page"): web/ and its one dependency, uPlot, installed from
# the npm registry by scripts/setup.sh (npm ci --prefix web, pinned by web/package-lock.json), embedded in the
# binary so that the page works from any install with no internet and no files to find at run time.
set(dishmotion_www_root ${PROJECT_SOURCE_DIR}/web)
set(dishmotion_uplot ${dishmotion_www_root}/node_modules/uplot)
if(NOT EXISTS ${dishmotion_uplot}/dist/uPlot.iife.min.js)
  message(FATAL_ERROR "The operator's page needs uPlot in ${dishmotion_uplot}: run scripts/setup.sh, or "
                      "'npm ci --prefix web' (or configure with -DDISHMOTION_BUILD_DAEMON=OFF)")
endif()
set(www_sources)
foreach(pair IN ITEMS "index.html|${dishmotion_www_root}/index.html" "app.js|${dishmotion_www_root}/app.js"
                      "app.css|${dishmotion_www_root}/app.css" "favicon.svg|${dishmotion_www_root}/favicon.svg"
                      "uplot_js|${dishmotion_uplot}/dist/uPlot.iife.min.js"
                      "uplot_css|${dishmotion_uplot}/dist/uPlot.min.css" "uplot_license|${dishmotion_uplot}/LICENSE")
  string(REPLACE "|" ";" pair "${pair}")
  list(GET pair 0 name)
  list(GET pair 1 input)
  string(MAKE_C_IDENTIFIER "${name}" id)
  set(output ${CMAKE_CURRENT_BINARY_DIR}/www_${id}.cpp)
  add_custom_command(OUTPUT ${output}
    COMMAND ${CMAKE_COMMAND} -DINPUT=${input} -DOUTPUT=${output} -DNAME=${id} -DNAMESPACE=dishmotiond::www
            -P ${PROJECT_SOURCE_DIR}/cmake/embed.cmake
    DEPENDS ${input} ${PROJECT_SOURCE_DIR}/cmake/embed.cmake
    COMMENT "Embedding ${input}")
  list(APPEND www_sources ${output})
endforeach()
install(FILES ${dishmotion_uplot}/LICENSE DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/dishmotion RENAME uPlot.LICENSE)

# The service's API from a client (api_client.hpp): `dishmotion ctl`, indi_dishmotion, DishmotionDS.
add_library(dishmotion_api_client STATIC api_client.cpp)
target_include_directories(dishmotion_api_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
find_package(Threads REQUIRED)
target_link_libraries(dishmotion_api_client PUBLIC nlohmann_json::nlohmann_json Threads::Threads PRIVATE Boost::headers
                      fmt::fmt)
dishmotion_warnings(dishmotion_api_client)
# Asio and Beast, inlined here, trip GCC 12's -Wnull-dereference and -Wmaybe-uninitialized: false positives.
target_compile_options(dishmotion_api_client PRIVATE -Wno-null-dereference -Wno-maybe-uninitialized)

add_executable(dishmotiond dishmotiond.cpp fronts.cpp page.cpp ${www_sources})
target_link_libraries(dishmotiond PRIVATE dishmotion::service dishmotion::hal Boost::headers CLI11::CLI11 fmt::fmt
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
  target_link_libraries(indi_dishmotion PRIVATE ${INDI_DRIVER_LIBRARY} ${NOVA_LIBRARY} dishmotion_api_client
                        Threads::Threads)
  dishmotion_warnings(indi_dishmotion)
  target_compile_options(indi_dishmotion PRIVATE -Wno-null-dereference -Wno-maybe-uninitialized)  # Asio, as above
  install(TARGETS indi_dishmotion RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
else()
  message(WARNING "libindi-dev or libnova-dev not found: indi_dishmotion is not built (scripts/setup.sh installs them)")
endif()


# DishmotionDS: the Tango Controls device server (docs/tango.md), a client of dishmotiond's API (api_client).
# Debian's libtango-dev 9.3 (omniORB 4.2, ZeroMQ), found through its pkg-config file.
pkg_check_modules(TANGO IMPORTED_TARGET tango)
if(TANGO_FOUND)
  add_executable(DishmotionDS tango/main.cpp tango/positioner.cpp tango/array.cpp tango/classes.cpp)
  # Tango's headers as system headers: they use what C++20 deprecates (std::binary_function, …).
  target_include_directories(DishmotionDS SYSTEM PRIVATE ${TANGO_INCLUDE_DIRS})
  target_link_libraries(DishmotionDS PRIVATE ${TANGO_LINK_LIBRARIES} dishmotion_api_client dishmotion::dishmotion fmt::fmt
                        Threads::Threads)
  target_compile_options(DishmotionDS PRIVATE ${TANGO_CFLAGS_OTHER})
  dishmotion_warnings(DishmotionDS)
  # Asio, as above; Tango's CORBA types convert between int widths in their own inline code.
  target_compile_options(DishmotionDS PRIVATE -Wno-null-dereference -Wno-maybe-uninitialized)
  install(TARGETS DishmotionDS RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
else()
  message(WARNING "libtango-dev not found: DishmotionDS is not built (scripts/setup.sh installs it)")
endif()
