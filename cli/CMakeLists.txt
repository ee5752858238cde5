add_executable(roomtrace main.cpp cmd_info.cpp cmd_convert.cpp cmd_synth.cpp cmd_eval.cpp cmd_planes.cpp cmd_reconstruct.cpp cmd_run_job.cpp cmd_serve.cpp cmd_train.cpp inputs.cpp progress_bar.cpp)
target_link_libraries(roomtrace PRIVATE roomtrace_io roomtrace_preprocess roomtrace_synth roomtrace_eval roomtrace_planes roomtrace_room roomtrace_job roomtrace_server CLI11::CLI11)
