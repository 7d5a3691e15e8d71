# cwp_plot: PNG figures drawn with cairo (lines, markers, circles, axes, legend).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
add_library(cwp_plot figure.cc)
target_link_libraries(cwp_plot PUBLIC cwp_core PRIVATE PkgConfig::CAIRO)
cwp_add_test(figure_test SOURCES figure_test.cc LIBS cwp_plot cwp_render)
