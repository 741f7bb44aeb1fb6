# Runs COMMAND with an unknown option and checks its exit status is EXPECTED (CTest's WILL_FAIL
# only tells zero from non-zero).
execute_process(COMMAND ${COMMAND} info --bogus RESULT_VARIABLE status OUTPUT_QUIET ERROR_QUIET)
if(NOT status EQUAL EXPECTED)
    message(FATAL_ERROR "exit status ${status}, expected ${EXPECTED}")
endif()
