add_library(cwp_core dataset.cc file_util.cc)
target_include_directories(cwp_core PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(cwp_core PUBLIC Eigen3::Eigen)
cwp_add_test(dataset_test SOURCES dataset_test.cc LIBS cwp_core)
