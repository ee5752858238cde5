# Benchmarks: run by hand (not in ctest); each prints throughput and peak RSS.
add_executable(bench_io bench_io.cpp)
target_link_libraries(bench_io PRIVATE roomtrace_io roomtrace_preprocess)
