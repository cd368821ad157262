add_subdirectory(core)
add_subdirectory(station)
add_subdirectory(drivers)
