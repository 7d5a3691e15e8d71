# cwp_pipeline: the paper's section-4 system from the layers below it (latent
# datasets e = s(I) - s(I*), image-feedback controllers u = c(e)), the operations
# behind the simulator and learning commands (collect, train-encoder,
# encode-dataset, learn, train-rl, evaluate, online learning, log, compare), and
# `cwp run`: its stages, their cache and the report.
add_library(cwp_pipeline latent.cc camera_setup.cc commands.cc rl_command.cc sim_commands.cc
            encoder_commands.cc online_command.cc system_commands.cc run_config.cc run_command.cc
            stage_journal.cc)
target_link_libraries(cwp_pipeline PUBLIC cwp_report cwp_rl cwp_vision cwp_dlearning cwp_render
                      cwp_evaluation cwp_flightdata cwp_learn cwp_core)
cwp_add_test(latent_test SOURCES latent_test.cc LIBS cwp_pipeline cwp_render)
cwp_add_test(stage_journal_test SOURCES stage_journal_test.cc LIBS cwp_pipeline)
