# Google Benchmark programs (not part of the test run; smoke-run by ctest label bench)
add_executable(lyapunov_bench lyapunov_bench.cc)
target_link_libraries(lyapunov_bench PRIVATE cwp_lyapunov benchmark::benchmark)
