# cwp_dlearning: Algorithm 1 (D-function, policy improvement, offline/online).
# Public header d_learning.h is torch-free; networks.h is internal.
add_library(cwp_dlearning d_learning.cc dlearning_json.cc networks.cc policy_improvement.cc
            torchscript_export.cc)
cwp_private_headers(cwp_dlearning learn dlearning)
target_link_libraries(cwp_dlearning PUBLIC cwp_lyapunov cwp_systems PRIVATE cwp_learn nlohmann_json::nlohmann_json
                      ${OPENBLAS_LIBRARY})
target_include_directories(cwp_dlearning SYSTEM PRIVATE "${OPENBLAS_INCLUDE_DIR}")
cwp_add_test(d_learning_test SOURCES d_learning_test.cc LIBS cwp_dlearning cwp_learn)
cwp_add_test(policy_improvement_test SOURCES policy_improvement_test.cc LIBS cwp_dlearning cwp_learn
             "${TORCH_LIBRARIES}")
