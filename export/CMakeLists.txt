# The exporters: tinygltf (GLB) and assimp (OBJ) are included only here.
find_package(TinyGLTF REQUIRED)
find_package(assimp REQUIRED)
find_package(OpenSSL REQUIRED)
add_library(roomtrace_export STATIC mesh.cpp glb.cpp obj.cpp ifc.cpp)
target_include_directories(roomtrace_export PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(roomtrace_export PUBLIC nlohmann_json::nlohmann_json PRIVATE roomtrace_core TinyGLTF::TinyGLTF assimp::assimp OpenSSL::Crypto)
# plan.png: OpenCV drawing in its own target.
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
add_library(roomtrace_export_plan STATIC plan.cpp)
target_include_directories(roomtrace_export_plan PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(roomtrace_export_plan PUBLIC nlohmann_json::nlohmann_json PRIVATE roomtrace_core roomtrace_imageio opencv_core opencv_imgproc)
