find_package(benchmark REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(GSL REQUIRED IMPORTED_TARGET gsl)

# Benchmarks are built with the project and run by hand (or by scripts/bench.sh); never as timed unit tests.
add_executable(dishmotion_bench bench_main.cpp bench_subreflector.cpp bench_xy.cpp bench_drives.cpp bench_motion.cpp bench_operations.cpp bench_loops.cpp)
target_link_libraries(dishmotion_bench PRIVATE dishmotion::dishmotion benchmark::benchmark PkgConfig::GSL fmt::fmt)
dishmotion_warnings(dishmotion_bench)
# The replacement new/delete (allocation counter) pair malloc/free on purpose.
target_compile_options(dishmotion_bench PRIVATE -Wno-mismatched-new-delete)

# The service in real time (scripts/bench.sh runs it; not in the smoke run: it takes its --seconds per rate).
add_executable(dishmotion_bench_service bench_service.cpp)
target_link_libraries(dishmotion_bench_service PRIVATE dishmotion::service fmt::fmt)
dishmotion_warnings(dishmotion_bench_service)

# The drives' read + write on LinuxCNC's HAL beside the simulated ones (scripts/bench.sh, inside a HAL session).
if(DISHMOTION_HAVE_HAL)
  add_executable(dishmotion_bench_hal bench_hal.cpp)
  target_link_libraries(dishmotion_bench_hal PRIVATE dishmotion::hal dishmotion::service fmt::fmt)
  dishmotion_warnings(dishmotion_bench_hal)
endif()

# CI compiles these at -O1 (DISHMOTION_QUICK_TEST_BUILD): the code under test keeps its own flags.
if(DISHMOTION_QUICK_TEST_BUILD)
  target_compile_options(dishmotion_bench PRIVATE -O1)
  target_compile_options(dishmotion_bench_service PRIVATE -O1)
endif()
