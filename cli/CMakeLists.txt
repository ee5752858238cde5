add_executable(roomtrace main.cpp cmd_info.cpp)
target_link_libraries(roomtrace PRIVATE roomtrace_io roomtrace_preprocess CLI11::CLI11)
