# The JSON Schemas of cwp's JSON outputs (README.md here) and their test:
# validate.py checks the committed docs/results and what a few fast cwp commands
# write against them, and that broken copies fail (schema_test.py).
# The interpreter is the one the top-level CMakeLists.txt found (Debian's).
execute_process(COMMAND ${Python3_EXECUTABLE} -c "import jsonschema"
                RESULT_VARIABLE cwp_jsonschema_missing OUTPUT_QUIET ERROR_QUIET)
if(cwp_jsonschema_missing)
  message(FATAL_ERROR
    "The test JsonOutputsMatchSchemas needs the Python module jsonschema, which "
    "${Python3_EXECUTABLE} cannot import. Install python3-jsonschema (scripts/install-deps.sh), "
    "point CMake at an interpreter that has it (-DPython3_EXECUTABLE=/usr/bin/python3), "
    "or configure with -DCWP_BUILD_TESTS=OFF.")
endif()
add_test(NAME JsonOutputsMatchSchemas
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/schema_test.py
                 --cwp $<TARGET_FILE:cwp> --schemas ${CMAKE_CURRENT_SOURCE_DIR}
                 --results ${CMAKE_SOURCE_DIR}/docs/results)
# About 15 s on 2 cores; the timeout leaves room for a loaded machine.
set_tests_properties(JsonOutputsMatchSchemas PROPERTIES TIMEOUT 120)
cwp_tests_hold_one_core()
