add_library(roomtrace_room STATIC room.cpp room_json.cpp)
target_link_libraries(roomtrace_room PUBLIC roomtrace_planes PRIVATE roomtrace_geometry2d Eigen3::Eigen)
