# cmake -DREADME=README.md -DEXAMPLE=tests/consumer/readme_drr.cpp -P check_readme_example.cmake
#
# Fails unless README holds EXAMPLE, character for character, as a ```cpp block: the block that
# starts with EXAMPLE's first line (which names the file), so that the README shows the program
# the package test builds and runs.
file(READ ${README} readme)
file(READ ${EXAMPLE} example)
string(FIND "${example}" "\n" first_line_end)
string(SUBSTRING "${example}" 0 ${first_line_end} first_line)
string(FIND "${readme}" "```cpp\n${first_line}\n" start)
if(start EQUAL -1)
    message(FATAL_ERROR "${README}: no ```cpp block starting with \"${first_line}\"")
endif()
math(EXPR start "${start} + 7")
string(SUBSTRING "${readme}" ${start} -1 rest)
string(FIND "${rest}" "\n```\n" end)
math(EXPR end "${end} + 1")
string(SUBSTRING "${rest}" 0 ${end} block)
if(NOT block STREQUAL example)
    file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/readme_example.cpp "${block}")
    message(FATAL_ERROR "${README}'s example differs from ${EXAMPLE}: diff ${EXAMPLE} "
                        "${CMAKE_CURRENT_BINARY_DIR}/readme_example.cpp")
endif()
message(STATUS "${README} shows ${EXAMPLE} as it is")
