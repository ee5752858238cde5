add_library(roomtrace_io STATIC
  byte_reader.cpp formats.cpp ply.cpp text.cpp pcd.cpp las.cpp tdtk.cpp manifest.cpp ply_writer.cpp e57.cpp e57_writer.cpp)
target_link_libraries(roomtrace_io PUBLIC roomtrace_core PRIVATE Eigen3::Eigen ${LZF_LIBRARY} pugixml)
target_include_directories(roomtrace_io PRIVATE ${LZF_INCLUDE_DIR})
