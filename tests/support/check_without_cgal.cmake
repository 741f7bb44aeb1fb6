# cmake -DCOMPILER=c++ -DROOT=dir -DINCLUDES=a,b -DHEADERS=x,y -DSCRATCH=dir
#       -P check_without_cgal.cmake
#
# Compiles every header of HEADERS alone (from a source in SCRATCH that includes it), with the
# include folders INCLUDES (both relative to ROOT), and fails if one does not compile or opens any
# of CGAL's headers: CGAL sits on the system include path, so compiling alone would not show that
# a header needs it; the compiler's list of the headers it opens (-H) does.
string(REPLACE "," ";" headers "${HEADERS}")
string(REPLACE "," ";" includes "${INCLUDES}")
list(TRANSFORM includes PREPEND "-I${ROOT}/")
set(failures "")
set(source ${SCRATCH}/without_cgal.cpp)
foreach(header IN LISTS headers)
    file(WRITE ${source} "#include \"${ROOT}/${header}\"\n")
    set(compile ${COMPILER} -std=c++20 -fsyntax-only ${includes} ${source})
    execute_process(COMMAND ${compile} -H RESULT_VARIABLE status ERROR_VARIABLE opened)
    if(NOT status EQUAL 0)
        execute_process(COMMAND ${compile} ERROR_VARIABLE diagnostics)
        string(APPEND failures "${header}: does not compile\n${diagnostics}\n")
    elseif(opened MATCHES "\\.+ ([^\n]*/CGAL/[^\n]*)")
        string(APPEND failures "${header}: opens ${CMAKE_MATCH_1}\n")
    endif()
endforeach()
list(LENGTH headers count)
if(failures)
    message(FATAL_ERROR "${failures}")
endif()
message(STATUS "${count} headers compile without CGAL")
