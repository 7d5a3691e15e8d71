# cwp_sim: the multicopter visual-servoing simulator: vehicle models, scenario.
add_library(cwp_sim vehicle.cc scenario.cc sim_json.cc)
target_link_libraries(cwp_sim PUBLIC cwp_core nlohmann_json::nlohmann_json)
cwp_add_test(vehicle_test SOURCES vehicle_test.cc LIBS cwp_sim)
cwp_add_test(scenario_test SOURCES scenario_test.cc LIBS cwp_sim)
