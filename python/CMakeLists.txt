# The Python module `dishmotion`: the extension _dishmotion (pybind11) and the package around it, laid out in
# ${CMAKE_BINARY_DIR}/python so that PYTHONPATH=build/python imports it from the build tree.
#
# The interpreter is Debian's /usr/bin/python3 unless PYTHON_EXECUTABLE is given: numpy, pytest and matplotlib
# come from Debian's packages (scripts/setup.sh), which that interpreter sees.
if(NOT DEFINED PYTHON_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(PYTHON_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter for the module and its tests")
endif()
find_package(pybind11 2.10 CONFIG REQUIRED)

pybind11_add_module(_dishmotion MODULE
  src/module.cpp
  src/bind_core.cpp
  src/bind_subreflector.cpp
  src/bind_xy.cpp
  src/bind_drives.cpp
  src/bind_motion.cpp
  src/bind_operations.cpp)
target_link_libraries(_dishmotion PRIVATE dishmotion::dishmotion fmt::fmt)
dishmotion_warnings(_dishmotion)
set(package_dir ${CMAKE_BINARY_DIR}/python/dishmotion)
set_target_properties(_dishmotion PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${package_dir})
configure_file(dishmotion/__init__.py ${package_dir}/__init__.py COPYONLY)

# Installed next to Debian's own modules by default (a prefix's lib/python3/dist-packages).
set(DISHMOTION_PYTHON_INSTALL_DIR "lib/python3/dist-packages" CACHE PATH
    "Where the Python package is installed, relative to the prefix")
install(TARGETS _dishmotion LIBRARY DESTINATION ${DISHMOTION_PYTHON_INSTALL_DIR}/dishmotion)
install(FILES dishmotion/__init__.py DESTINATION ${DISHMOTION_PYTHON_INSTALL_DIR}/dishmotion)

if(DISHMOTION_BUILD_TESTS)
  add_test(NAME python_tests
           COMMAND ${PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_tests PROPERTIES ENVIRONMENT
    "PYTHONPATH=${CMAKE_BINARY_DIR}/python;DISHMOTION_CLI=$<TARGET_FILE:dishmotion_cli>;DISHMOTION_SOURCE_DIR=${PROJECT_SOURCE_DIR};MPLBACKEND=Agg")
endif()
