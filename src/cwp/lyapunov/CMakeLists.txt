add_library(cwp_lyapunov lyapunov_program.cc)
target_link_libraries(cwp_lyapunov PUBLIC cwp_core PRIVATE SDPA::sdpa Threads::Threads)
cwp_add_test(lyapunov_program_test SOURCES lyapunov_program_test.cc LIBS cwp_lyapunov cwp_systems)
