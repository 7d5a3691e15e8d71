add_library(cwp_systems system.cc linear_trajectories.cc lqr.cc)
target_link_libraries(cwp_systems PUBLIC cwp_core)
cwp_add_test(system_test SOURCES system_test.cc LIBS cwp_systems)
