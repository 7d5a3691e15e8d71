# cwp_report: the conventions of every output (provenance, format tags, atomic
# JSON, progress lines, exit codes), the controller registry, the results tables
# and the run's HTML report with its evidence. Below every learning layer: the
# program links it without libtorch or ViSP.
add_library(cwp_report report.cc progress.cc tables.cc controllers.cc run_report.cc
            run_evidence.cc svg_plot.cc)
target_link_libraries(cwp_report PUBLIC cwp_plot cwp_core nlohmann_json::nlohmann_json)
cwp_add_test(progress_test SOURCES progress_test.cc LIBS cwp_report)
cwp_add_test(controllers_test SOURCES controllers_test.cc LIBS cwp_report)
