# cwp_learn: libtorch networks and training utilities. Torch stays in this
# layer's .cc files and internal headers (mlp.h, data_parallel.h); threads.h,
# job_channel.h and job_pool.h are torch-free.
add_library(cwp_learn threads.cc mlp.cc data_parallel.cc job_channel.cc job_pool.cc)
cwp_private_headers(cwp_learn learn)
target_link_libraries(cwp_learn PUBLIC cwp_core "${TORCH_LIBRARIES}" PRIVATE ${CMAKE_DL_LIBS})
cwp_add_test(mlp_test SOURCES mlp_test.cc LIBS cwp_learn)
cwp_add_test(job_pool_test SOURCES job_pool_test.cc LIBS cwp_learn)
cwp_add_test(data_parallel_test SOURCES data_parallel_test.cc LIBS cwp_learn)
# The heartbeat and silence tests mostly sleep through their limits.
cwp_add_test(job_channel_test SOURCES job_channel_test.cc LIBS cwp_learn
             REALTIME "JobChannel.APartLongerThanTheSilenceLimit*:JobChannel.AProcessGoneSilent*")
