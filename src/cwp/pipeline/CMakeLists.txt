# cwp_pipeline: the paper's section-4 system from the layers below it: latent
# datasets e = s(I) - s(I*), image-feedback controllers u = c(e).
add_library(cwp_pipeline latent.cc)
target_link_libraries(cwp_pipeline PUBLIC cwp_vision cwp_dlearning cwp_evaluation cwp_flightdata cwp_core)
cwp_add_test(latent_test SOURCES latent_test.cc LIBS cwp_pipeline cwp_render)
