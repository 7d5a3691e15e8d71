# The command-line layer: argument parsing and the calls into the layers below
# (command_table.h, docs/architecture.md "Startup"):
#  - cwp_cli: what the program runs itself (`lyapunov`; `tables` is cwp_report's);
#    links no libtorch, ViSP, HDF5 or libavcodec;
#  - the command module libcwp_commands.so over every other command (cwp_flight
#    and cwp_pipeline: libtorch, ViSP, ...), which the program loads with dlopen;
#  - the program `cwp`: argument parsing, cwp_cli, and the module's loader.
add_library(cwp_cli lyapunov_command.cc)
target_link_libraries(cwp_cli PUBLIC cwp_report cwp_lyapunov cwp_systems cwp_core)

# The module sits beside the program in the build tree and in LIBDIR/cwp when
# installed; the program looks in both (command_loader.cc).
add_library(cwp_commands MODULE command_module.cc config_reference.cc)
target_link_libraries(cwp_commands PRIVATE cwp_cli cwp_flight cwp_pipeline)
# Only cwp_command_table_v1 is exported: the static layers' symbols stay local to
# the module (--exclude-libs), so they cannot collide with the program's copies.
target_link_options(cwp_commands PRIVATE -Wl,--exclude-libs,ALL)
set_target_properties(cwp_commands PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}
                      CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
install(TARGETS cwp_commands LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/cwp)

file(RELATIVE_PATH CWP_MODULE_RELATIVE_PATH ${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}
     ${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR}/cwp/libcwp_commands.so)
add_executable(cwp main.cc command_loader.cc)
target_compile_definitions(cwp PRIVATE CWP_MODULE_RELATIVE_PATH="${CWP_MODULE_RELATIVE_PATH}")
target_link_libraries(cwp PRIVATE cwp_cli CLI11::CLI11 ${CMAKE_DL_LIBS})
# Only the libraries the program calls are loaded at its start: cwp_report's
# figures (cairo) stay out of `cwp --version`.
target_link_options(cwp PRIVATE -Wl,--as-needed)
set_target_properties(cwp PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
# Building `cwp` builds the module it loads.
add_dependencies(cwp cwp_commands)

cwp_add_test(cli_test SOURCES cli_test.cc LIBS cwp_flight cwp_pipeline LONG "*EndToEnd*")
if(CWP_BUILD_TESTS)
  add_dependencies(cli_test cwp)
  # The README's results tables against `cwp tables` on the committed result files.
  # docs/config-reference.md against `cwp config-reference`.
  add_test(NAME ConfigReferenceIsCurrent
           COMMAND bash -c "$<TARGET_FILE:cwp> config-reference | diff -u ${CMAKE_SOURCE_DIR}/docs/config-reference.md -")
  add_test(NAME ReadmeTablesAreCurrent
           COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/readme_tables.sh --check --cwp $<TARGET_FILE:cwp>)
endif()
cwp_tests_hold_one_core()
