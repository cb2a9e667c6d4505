# One warnings policy for every target of the project.
function(lidar_set_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual -Wnull-dereference
    -Wdouble-promotion -Wimplicit-fallthrough)
  if(LIDAR_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
