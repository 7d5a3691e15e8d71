# FindSDPA: Debian's libsdpa-dev ships a header, a static library and a make.inc
# listing the MUMPS / LAPACK / BLAS it was built against, but no CMake config.
# Defines the imported target SDPA::sdpa.
find_path(SDPA_INCLUDE_DIR sdpa_call.h)
find_library(SDPA_LIBRARY NAMES libsdpa.a sdpa PATHS /usr/lib)
# Link line from /usr/share/sdpa/make.inc (SDPA_LIBS): sequential MUMPS, then
# LAPACK/BLAS and the Fortran runtime.
find_library(SDPA_DMUMPS NAMES libdmumps_seq.a dmumps_seq)
find_library(SDPA_MUMPS_COMMON NAMES libmumps_common_seq.a mumps_common_seq)
find_library(SDPA_MPISEQ NAMES libmpiseq_seq.a mpiseq_seq)
find_library(SDPA_PORD NAMES libpord_seq.a pord_seq)
find_library(SDPA_SCOTCH NAMES scotch)
find_library(SDPA_ESMUMPS NAMES esmumps)
find_package(LAPACK REQUIRED)
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(SDPA REQUIRED_VARS SDPA_INCLUDE_DIR SDPA_LIBRARY
  SDPA_DMUMPS SDPA_MUMPS_COMMON SDPA_MPISEQ SDPA_PORD)
if(SDPA_FOUND AND NOT TARGET SDPA::sdpa)
  add_library(SDPA::sdpa INTERFACE IMPORTED)
  set_target_properties(SDPA::sdpa PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${SDPA_INCLUDE_DIR}")
  target_link_libraries(SDPA::sdpa INTERFACE ${SDPA_LIBRARY} ${SDPA_DMUMPS} ${SDPA_MUMPS_COMMON}
    ${SDPA_MPISEQ} ${SDPA_PORD} ${SDPA_ESMUMPS} ${SDPA_SCOTCH} ${LAPACK_LIBRARIES} gfortran quadmath pthread)
endif()
