# The Python module `cwp` (pybind11 from Debian): the package directory
# python/cwp (its __init__.py and the extension _cwp) is assembled in
# BUILD/python, which the tests put on PYTHONPATH, and installed into
# CWP_PYTHON_INSTALL_DIR.
find_package(pybind11 2.10 CONFIG REQUIRED)
# NO_EXTRAS: without pybind11's link-time optimization, whose serial LTRANS step
# prints a warning and adds a minute to the link; the module's symbols stay hidden.
pybind11_add_module(_cwp NO_EXTRAS cwp_module.cc)
target_link_libraries(_cwp PRIVATE cwp_dlearning cwp_lyapunov cwp_flightdata cwp_sim cwp_systems)
set_target_properties(_cwp PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python/cwp)
configure_file(cwp/__init__.py ${CMAKE_BINARY_DIR}/python/cwp/__init__.py COPYONLY)
set(CWP_PYTHON_INSTALL_DIR
    ${CMAKE_INSTALL_LIBDIR}/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages
    CACHE STRING "Where the Python package cwp is installed, relative to the prefix")
install(TARGETS _cwp LIBRARY DESTINATION ${CWP_PYTHON_INSTALL_DIR}/cwp)
install(FILES cwp/__init__.py DESTINATION ${CWP_PYTHON_INSTALL_DIR}/cwp)

if(CWP_BUILD_TESTS)
  # pytest: the module's tests, those of the scripts (scripts/*_test.py) and of the
  # benchmarks and their peers (bench/*_test.py, bench/peers/*_test.py).
  add_test(NAME PythonTests
           COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider --import-mode=importlib
                   ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_SOURCE_DIR}/scripts ${CMAKE_SOURCE_DIR}/bench)
  set_tests_properties(PythonTests PROPERTIES TIMEOUT 600
                       ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;CWP_BINARY_DIR=${CMAKE_BINARY_DIR};CWP_SOURCE_DIR=${CMAKE_SOURCE_DIR}")
endif()
cwp_tests_hold_one_core()
