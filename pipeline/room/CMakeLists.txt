# CGAL (arrangement) and Boost.Graph (max-flow) stay in plan_complex.cpp.
find_package(CGAL REQUIRED)
add_library(roomtrace_room STATIC room.cpp room_json.cpp storey.cpp plan_complex.cpp)
target_link_libraries(roomtrace_room PUBLIC roomtrace_planes roomtrace_geometry2d PRIVATE Eigen3::Eigen CGAL::CGAL)
# CGAL's arrangement iterators downcast DCEL records to their derived face/halfedge types by
# design; UBSan's vptr check reports each one. Off for this one file under the sanitizers.
set_source_files_properties(plan_complex.cpp PROPERTIES COMPILE_OPTIONS "$<$<CONFIG:Debug>:-fno-sanitize=vptr>")
