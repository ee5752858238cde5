# The only CGAL user so far: 2D alpha shapes and convex hulls behind a plain interface.
find_package(CGAL REQUIRED)
add_library(roomtrace_geometry2d STATIC hull2d.cpp)
target_link_libraries(roomtrace_geometry2d PUBLIC roomtrace_core PRIVATE CGAL::CGAL)
