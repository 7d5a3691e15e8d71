# cwp_render: pinhole camera, scene rendering (ViSP vpImageSimulator), image
# perturbations, contact sheets, PNG I/O.
#
# ViSP 3.5's headers do not compile as C++20 with GCC 12 (docs/notes/
# issue3-research.md, section 0), so this target is C++17 and links ViSP
# PRIVATE; its public headers include no ViSP and compile as C++20.
# find_package(VISP) sets CMAKE_CXX_STANDARD 17 and appends -fopenmp in the
# calling scope, hence the function() (the imported targets stay visible).
function(cwp_render_find_visp)
  find_package(VISP 3.5 REQUIRED COMPONENTS visp_core visp_io visp_robot visp_visual_features visp_vs)
endfunction()
cwp_render_find_visp()
find_package(PNG REQUIRED)

add_library(cwp_render camera.cc scene_renderer.cc perturbation.cc camera_stream.cc contact_sheet.cc image_io.cc
            photometric_vs.cc)
set_target_properties(cwp_render PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
target_link_libraries(cwp_render PUBLIC cwp_sim cwp_core Eigen3::Eigen
                                 PRIVATE visp_core visp_io visp_robot visp_visual_features PNG::PNG)
# On the one file that reads them: the source tree's path in a definition makes
# a compilation differ from clone to clone, which ccache cannot share.
set(scene_paths CWP_RENDER_DEFAULT_SCENE="${PROJECT_SOURCE_DIR}/assets/klimt.png"
                CWP_RENDER_INSTALLED_SCENE="${CMAKE_INSTALL_FULL_DATADIR}/cwp/assets/klimt.png")
set_source_files_properties(scene_renderer.cc PROPERTIES COMPILE_DEFINITIONS "${scene_paths}")

cwp_add_test(camera_test SOURCES camera_test.cc LIBS cwp_render)
cwp_add_test(scene_renderer_test SOURCES scene_renderer_test.cc LIBS cwp_render)
cwp_add_test(perturbation_test SOURCES perturbation_test.cc LIBS cwp_render)
cwp_add_test(camera_stream_test SOURCES camera_stream_test.cc LIBS cwp_render)
cwp_add_test(contact_sheet_test SOURCES contact_sheet_test.cc LIBS cwp_render)
cwp_add_test(photometric_vs_test SOURCES photometric_vs_test.cc LIBS cwp_render cwp_evaluation)
