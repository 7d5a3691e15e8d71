# OpenSSL's libcrypto: SHA-256 content hashes of artefacts (sha256.h).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(cwp_core dataset.cc file_util.cc image_resize.cc json_strict.cc sha256.cc statistics.cc
            thread_budget.cc distributed_options.cc)
target_include_directories(cwp_core PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
                           $<BUILD_INTERFACE:${CWP_GENERATED_DIR}>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cwp_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json PRIVATE OpenSSL::Crypto)
cwp_add_test(dataset_test SOURCES dataset_test.cc LIBS cwp_core)
cwp_add_test(file_util_test SOURCES file_util_test.cc LIBS cwp_core nlohmann_json::nlohmann_json)
cwp_add_test(sha256_test SOURCES sha256_test.cc LIBS cwp_core)
cwp_add_test(image_resize_test SOURCES image_resize_test.cc LIBS cwp_core)
cwp_add_test(json_strict_test SOURCES json_strict_test.cc LIBS cwp_core)
cwp_add_test(statistics_test SOURCES statistics_test.cc LIBS cwp_core)
cwp_add_test(options_table_test SOURCES options_table_test.cc LIBS cwp_core)
cwp_add_test(thread_budget_test SOURCES thread_budget_test.cc LIBS cwp_core)
