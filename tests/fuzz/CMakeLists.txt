# libFuzzer target for the daemon's HTTP front and cpp-httplib's parsing and routing behind it
# (http_fuzz.cpp). Built with clang (clang++-14 from Debian, -fsanitize=fuzzer,address,undefined)
# beside the gcc build, only when clang is found; ctest label fuzz runs it for 60 s from the corpus
# kept here (new inputs go to the build tree's corpus, not into the source tree).
find_program(RELICSCAN_CLANGXX NAMES clang++-14 clang++)
if(NOT RELICSCAN_CLANGXX)
	message(STATUS "no clang++: the HTTP fuzz target (tests/fuzz) is not built")
	return()
endif()
pkg_check_modules(RELICSCAN_HTTPLIB_FUZZ REQUIRED cpp-httplib)
set(out ${CMAKE_CURRENT_BINARY_DIR}/http_fuzz)
set(sources ${CMAKE_CURRENT_SOURCE_DIR}/http_fuzz.cpp ${CMAKE_SOURCE_DIR}/station/src/http_connection.cpp
	${CMAKE_SOURCE_DIR}/core/common/src/log.cpp)
add_custom_command(OUTPUT ${out}
	COMMAND ${RELICSCAN_CLANGXX} -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined
		${RELICSCAN_HTTPLIB_FUZZ_CFLAGS} -DSPDLOG_SHARED_LIB -DSPDLOG_COMPILED_LIB -DSPDLOG_FMT_EXTERNAL
		-I${CMAKE_SOURCE_DIR}/station/src -I${CMAKE_SOURCE_DIR}/core/common/include
		${sources} -o ${out} -lcpp-httplib -lssl -lcrypto -lspdlog -lfmt -lpthread
	DEPENDS ${sources} ${CMAKE_SOURCE_DIR}/station/src/http_connection.h
	COMMENT "Building the HTTP fuzz target with ${RELICSCAN_CLANGXX}"
	VERBATIM)
add_custom_target(fuzz_http ALL DEPENDS ${out})
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/corpus)
add_test(NAME http_fuzz
	COMMAND ${out} -max_total_time=60 -max_len=32768 -timeout=10 -print_final_stats=1
		${CMAKE_CURRENT_BINARY_DIR}/corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
set_tests_properties(http_fuzz PROPERTIES LABELS fuzz TIMEOUT 180)
