# Benchmarks: run by hand (not in ctest); each prints throughput and peak RSS.
add_executable(bench_io bench_io.cpp)
target_link_libraries(bench_io PRIVATE roomtrace_io roomtrace_preprocess)

# CGAL's Efficient RANSAC is compiled only here, for comparison.
find_package(CGAL REQUIRED)
add_executable(bench_planes bench_planes.cpp)
target_link_libraries(bench_planes PRIVATE roomtrace_planes roomtrace_synth roomtrace_io CGAL::CGAL Eigen3::Eigen)

add_executable(bench_occlusion bench_occlusion.cpp)
target_link_libraries(bench_occlusion PRIVATE roomtrace_job roomtrace_synth)

find_package(OpenCV REQUIRED COMPONENTS core photo)
add_executable(bench_inpaint bench_inpaint.cpp)
target_link_libraries(bench_inpaint PRIVATE roomtrace_reconstruct roomtrace_core opencv_core opencv_photo)

add_executable(bench_e57 bench_e57.cpp)
target_link_libraries(bench_e57 PRIVATE roomtrace_io)
