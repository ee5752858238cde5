# PNG reading/writing with libpng (not OpenCV's codecs: they load GDAL and its ~130 libraries at
# every process start).
find_package(PNG REQUIRED)
add_library(roomtrace_imageio STATIC png.cpp)
target_link_libraries(roomtrace_imageio PUBLIC roomtrace_core PRIVATE PNG::PNG)
