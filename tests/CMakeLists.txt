include(GoogleTest)

# Where the shared real data lives: $RELICSCAN_TEST_DATA at run time, else ../shared/data.
get_filename_component(RELICSCAN_DEFAULT_TEST_DATA "${CMAKE_SOURCE_DIR}/../shared/data" ABSOLUTE)

add_library(relicscan_test_support INTERFACE)
target_include_directories(relicscan_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_compile_definitions(relicscan_test_support INTERFACE
	RELICSCAN_DEFAULT_TEST_DATA="${RELICSCAN_DEFAULT_TEST_DATA}"
	RELICSCAN_BINARY="$<TARGET_FILE:relicscan>")
target_link_libraries(relicscan_test_support INTERFACE GTest::gtest GTest::gtest_main)
# Designated initialisers with defaulted members are the tests' idiom.
target_compile_options(relicscan_test_support INTERFACE -Wno-missing-field-initializers)

add_subdirectory(unit)
add_subdirectory(integration)
add_subdirectory(daemon)
add_subdirectory(web)
add_subdirectory(fuzz)
add_subdirectory(packaging)
