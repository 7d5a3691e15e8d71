# Google Benchmark programs. Not part of the unit tests; ctest smoke-runs the
# smallest case of each (label "bench") so that they keep building and running.
add_executable(lyapunov_bench lyapunov_bench.cc)
target_link_libraries(lyapunov_bench PRIVATE cwp_lyapunov cwp_systems benchmark::benchmark benchmark::benchmark_main)
add_executable(dlearning_bench dlearning_bench.cc)
target_link_libraries(dlearning_bench PRIVATE cwp_dlearning benchmark::benchmark benchmark::benchmark_main)
if(CWP_BUILD_TESTS)
  add_test(NAME lyapunov_bench_smoke
           COMMAND lyapunov_bench --benchmark_filter=BM_Lyapunov_n4/1000/)
  add_test(NAME dlearning_bench_smoke
           COMMAND dlearning_bench --benchmark_filter=BM_DLearningIteration/27/)
  set_tests_properties(lyapunov_bench_smoke dlearning_bench_smoke PROPERTIES LABELS bench TIMEOUT 300)
endif()
add_executable(render_bench render_bench.cc)
target_link_libraries(render_bench PRIVATE cwp_render benchmark::benchmark benchmark::benchmark_main)
if(CWP_BUILD_TESTS)
  add_test(NAME render_bench_smoke COMMAND render_bench --benchmark_filter=BM_Render_Learning64x48)
  set_tests_properties(render_bench_smoke PROPERTIES LABELS bench TIMEOUT 300)
endif()
