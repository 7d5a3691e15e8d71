# cwp_tello: the DJI Tello SDK 2.0 link, H.264 video (libavcodec), the safety
# layer, flights with recording, pose sources, and the Tello emulator.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET libavcodec libavutil)
add_library(cwp_tello tello_protocol.cc udp.cc h264_framer.cc h264.cc tello_link.cc safety.cc pose_source.cc tello_config.cc
            flight.cc emulator.cc flight_record.cc)
target_link_libraries(cwp_tello PUBLIC cwp_sim cwp_flightdata Threads::Threads PRIVATE PkgConfig::LIBAV)
cwp_add_test(tello_protocol_test SOURCES tello_protocol_test.cc LIBS cwp_tello)
cwp_add_test(h264_test SOURCES h264_test.cc LIBS cwp_tello)
cwp_add_test(h264_framer_test SOURCES h264_framer_test.cc LIBS cwp_tello)
cwp_add_test(safety_test SOURCES safety_test.cc LIBS cwp_tello)
cwp_add_test(tello_flight_test SOURCES tello_flight_test.cc LIBS cwp_tello REALTIME "*")
