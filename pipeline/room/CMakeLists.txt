# CGAL (arrangement) and Boost.Graph (max-flow) stay in plan_complex.cpp.
find_package(CGAL REQUIRED)
add_library(roomtrace_room STATIC room.cpp room_json.cpp storey.cpp plan_complex.cpp)
target_link_libraries(roomtrace_room PUBLIC roomtrace_planes roomtrace_geometry2d PRIVATE Eigen3::Eigen CGAL::CGAL)
