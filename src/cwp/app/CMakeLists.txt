# cwp_app: the command-line program and its reports.
add_library(cwp_app progress.cc tables.cc system_commands.cc tello_commands.cc flight_figure.cc commands.cc rl_command.cc online_command.cc run_evidence.cc sim_commands.cc camera_setup.cc encoder_commands.cc run_command.cc run_report.cc report.cc svg_plot.cc)
target_link_libraries(cwp_app PUBLIC cwp_tello cwp_pipeline cwp_rl cwp_dlearning cwp_vision cwp_plot cwp_flightdata cwp_evaluation cwp_render cwp_learn nlohmann_json::nlohmann_json)
add_executable(cwp main.cc)
target_link_libraries(cwp PRIVATE cwp_app CLI11::CLI11)
set_target_properties(cwp PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
cwp_add_test(cli_test SOURCES cli_test.cc LIBS cwp_app SERIAL "*EndToEnd*")
cwp_add_test(progress_test SOURCES progress_test.cc LIBS cwp_app)
if(CWP_BUILD_TESTS)
  add_dependencies(cli_test cwp)
  # The README's results tables against `cwp tables` on the committed result files.
  add_test(NAME ReadmeTablesAreCurrent
           COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/readme_tables.sh --check --cwp $<TARGET_FILE:cwp>)
endif()
