# cwp_vision: image features by deep metric learning (ResNet-18 psi, perceptron
# phi, the paper's L_S loss), latent-space visual servoing (MLVS). libtorch in
# .cc files and internal headers (encoder_nets.h, encoder_impl.h) only; oneDNN
# in fused_encoder.cc only.
add_library(cwp_vision encoder_metadata.cc encoder_nets.cc encoder.cc encoder_torchscript.cc
                       fused_encoder.cc train_encoder.cc mlvs.cc)
cwp_private_headers(cwp_vision learn vision)
target_link_libraries(cwp_vision PUBLIC cwp_flightdata cwp_evaluation cwp_core
                                 PRIVATE cwp_learn nlohmann_json::nlohmann_json "${TORCH_LIBRARIES}"
                                         "${DNNL_LIBRARY}")
target_include_directories(cwp_vision SYSTEM PRIVATE "${DNNL_INCLUDE_DIR}")
cwp_add_test(encoder_test SOURCES encoder_test.cc LIBS cwp_vision cwp_learn cwp_render "${TORCH_LIBRARIES}")
cwp_add_test(fused_encoder_test SOURCES fused_encoder_test.cc LIBS cwp_vision "${TORCH_LIBRARIES}")
cwp_add_test(encoder_metadata_test SOURCES encoder_metadata_test.cc LIBS cwp_vision)
cwp_add_test(data_parallel_encoder_test SOURCES data_parallel_encoder_test.cc LIBS cwp_vision cwp_learn "${TORCH_LIBRARIES}")
