# cmake -DPATTERN=glob -P check_absent.cmake: fails if any file matches PATTERN (a refused run
# must leave no output, whole or partial).
file(GLOB found ${PATTERN}*)
if(found)
    message(FATAL_ERROR "left behind: ${found}")
endif()
