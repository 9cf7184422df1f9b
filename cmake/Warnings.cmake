# Compiler warnings for dishmotion's own targets; -Werror when DISHMOTION_WERROR is on (CI).
function(dishmotion_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
                                           -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Wnull-dereference
                                           -Wdouble-promotion -Wimplicit-fallthrough)
  if(DISHMOTION_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
