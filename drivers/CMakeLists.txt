# relicscan_drivers: hardware behind small interfaces (issue 4 fills this folder).
add_subdirectory(sim)
