# cwp_evaluation: closed-loop evaluation harness and the PBVS baseline.
add_library(cwp_evaluation evaluation.cc)
target_link_libraries(cwp_evaluation PUBLIC cwp_sim PRIVATE nlohmann_json::nlohmann_json)
cwp_add_test(evaluation_test SOURCES evaluation_test.cc
             LIBS cwp_evaluation nlohmann_json::nlohmann_json)
