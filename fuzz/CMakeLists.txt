# libFuzzer targets, one per parser (fuzz/fuzz_parser.cpp), with ASan and UBSan. Needs clang (Debian's clang and
# libclang-rt-14-dev): cmake -S . -B build/fuzz -DCMAKE_CXX_COMPILER=clang++ -DDISHMOTION_FUZZ=ON. The seed corpora
# are fuzz/corpus/<name>/; scripts/fuzz.sh runs them (briefly in the test command, for long with a count).
set(dishmotion_fuzz_parsers
  subreflector_config xy_config sites_config drives_config motor_catalog positioner_config receivers_config
  laser_tracker track_file friction_csv service_config)
set(index 0)
foreach(name IN LISTS dishmotion_fuzz_parsers)
  math(EXPR index "${index} + 1")
  add_executable(fuzz_${name} fuzz_parser.cpp)
  target_compile_definitions(fuzz_${name} PRIVATE DISHMOTION_FUZZ_PARSER=${index})
  target_link_libraries(fuzz_${name} PRIVATE dishmotion::dishmotion)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  dishmotion_warnings(fuzz_${name})
endforeach()

# What the service parses from its clients (fuzz/fuzz_service.cpp): a command's JSON body, an HTTP request to
# the API's router, the MSCU's registers (the Modbus front's handler), rotctld's lines.
set(dishmotion_fuzz_service command_json api mscu rotctld)
set(index 0)
foreach(name IN LISTS dishmotion_fuzz_service)
  math(EXPR index "${index} + 1")
  add_executable(fuzz_${name} fuzz_service.cpp)
  target_compile_definitions(fuzz_${name} PRIVATE DISHMOTION_FUZZ_SERVICE=${index})
  target_link_libraries(fuzz_${name} PRIVATE dishmotion::service)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  dishmotion_warnings(fuzz_${name})
endforeach()
