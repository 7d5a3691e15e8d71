add_library(cwp_lyapunov lyapunov_program.cc row_program.cc policy_evaluation.cc lyapunov_json.cc)
target_link_libraries(cwp_lyapunov PUBLIC cwp_core PRIVATE SDPA::sdpa Threads::Threads)
cwp_add_test(lyapunov_program_test SOURCES lyapunov_program_test.cc LIBS cwp_lyapunov cwp_systems)
cwp_add_test(policy_evaluation_test SOURCES policy_evaluation_test.cc LIBS cwp_lyapunov cwp_systems)
