add_library(roomtrace_core STATIC point_cloud.cpp point_source.cpp json_schema.cpp sysinfo.cpp atomic_file.cpp)
target_include_directories(roomtrace_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(roomtrace_core PUBLIC nlohmann_json::nlohmann_json PRIVATE roomtrace_schemas)
