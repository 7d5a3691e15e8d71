# cwp_flight: the commands that fly the Tello (or its emulator) with a learned
# image controller, record, replay and recover flights, and the flight figure.
add_library(cwp_flight tello_commands.cc tello_settings.cc flight_figure.cc)
target_link_libraries(cwp_flight PUBLIC cwp_pipeline cwp_tello cwp_plot cwp_core)
cwp_add_test(tello_settings_test SOURCES tello_settings_test.cc LIBS cwp_flight)
cwp_add_test(tello_commands_test SOURCES tello_commands_test.cc LIBS cwp_flight cwp_flightdata)
