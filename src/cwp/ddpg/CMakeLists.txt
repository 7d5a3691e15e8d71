# cwp_ddpg: the offline DDPG baseline. Its actor is a cwp::Policy, so it uses the
# D-learning layer's internal networks.h (the Policy network) — the one place a
# layer reads another's internal header, to keep one policy type for evaluation.
add_library(cwp_ddpg ddpg.cc)
target_link_libraries(cwp_ddpg PUBLIC cwp_dlearning cwp_core PRIVATE cwp_learn)
cwp_add_test(ddpg_test SOURCES ddpg_test.cc LIBS cwp_ddpg cwp_systems)
