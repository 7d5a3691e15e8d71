# cwp_flightdata: recorded flights (HDF5 file format, reader, writer) and the
# PBVS data collection over the scenario grid.
find_package(HDF5 REQUIRED COMPONENTS C)
# One name for HDF5 whether FindHDF5 made the imported target or only variables.
add_library(cwp_hdf5 INTERFACE)
if(TARGET hdf5::hdf5)
  target_link_libraries(cwp_hdf5 INTERFACE hdf5::hdf5)
else()
  target_include_directories(cwp_hdf5 INTERFACE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
  target_link_libraries(cwp_hdf5 INTERFACE ${HDF5_C_LIBRARIES})
  target_compile_definitions(cwp_hdf5 INTERFACE ${HDF5_DEFINITIONS})
endif()

add_library(cwp_flightdata flight_dataset.cc flight_journal.cc collect.cc)
target_link_libraries(cwp_flightdata PUBLIC cwp_sim cwp_core nlohmann_json::nlohmann_json
                      PRIVATE cwp_hdf5)
# The tests poke at HDF5 directly (corrupting chunks, dropping the complete attribute).
cwp_add_test(flight_dataset_test SOURCES flight_dataset_test.cc LIBS cwp_flightdata cwp_hdf5)
cwp_add_test(flight_journal_test SOURCES flight_journal_test.cc LIBS cwp_flightdata)
cwp_add_test(collect_test SOURCES collect_test.cc LIBS cwp_flightdata)
