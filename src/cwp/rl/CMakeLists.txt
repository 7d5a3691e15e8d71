# cwp_rl: the reinforcement-learning baselines (BC, DDPG, TD3+BC, IQL, CQL). Their
# actor is a cwp::Policy, so this layer uses the D-learning layer's internal
# networks.h (the Policy network): one policy type for every evaluation.
add_library(cwp_rl offline_rl.cc)
cwp_private_headers(cwp_rl learn dlearning)
target_link_libraries(cwp_rl PUBLIC cwp_dlearning cwp_core PRIVATE cwp_learn nlohmann_json::nlohmann_json)
cwp_add_test(offline_rl_test SOURCES offline_rl_test.cc LIBS cwp_rl cwp_systems cwp_learn)
