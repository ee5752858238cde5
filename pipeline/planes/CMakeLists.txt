add_library(roomtrace_planes STATIC rht.cpp ransac.cpp plane_common.cpp planes_json.cpp)
target_link_libraries(roomtrace_planes PUBLIC roomtrace_core PRIVATE roomtrace_geometry2d Eigen3::Eigen)
