add_library(roomtrace_eval STATIC eval.cpp)
target_link_libraries(roomtrace_eval PUBLIC roomtrace_core PRIVATE roomtrace_io roomtrace_imageio Eigen3::Eigen)
