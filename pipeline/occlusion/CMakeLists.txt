add_library(roomtrace_occlusion STATIC occlusion.cpp occlusion_json.cpp)
target_link_libraries(roomtrace_occlusion PUBLIC roomtrace_room roomtrace_imageio PRIVATE roomtrace_preprocess Eigen3::Eigen Threads::Threads)
