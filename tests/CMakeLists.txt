find_package(OpenCV REQUIRED COMPONENTS core photo)  # the depth-fill test compares with plain cv::inpaint
find_package(GTest REQUIRED)
include(GoogleTest)

set(RT_TEST_DEFS
  ROOMTRACE_TEST_DATA="${PROJECT_SOURCE_DIR}/tests/data"
  ROOMTRACE_SAMPLE_DATA="${PROJECT_SOURCE_DIR}/data/sample"
  ROOMTRACE_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data"
  ROOMTRACE_BIN="${CMAKE_BINARY_DIR}/bin/roomtrace")

add_executable(roomtrace_unit_tests
  pipeline/core/test_point_cloud.cpp
  pipeline/core/test_point_source.cpp
  pipeline/core/test_json_schema.cpp
  pipeline/io/test_ply.cpp
  pipeline/io/test_text.cpp
  pipeline/io/test_pcd.cpp
  pipeline/io/test_las.cpp
  pipeline/io/test_3dtk.cpp
  pipeline/io/test_manifest.cpp
  pipeline/io/test_invalid.cpp
  pipeline/io/test_real_data.cpp
  pipeline/preprocess/test_voxel.cpp
  pipeline/synth/test_synth.cpp
  pipeline/eval/test_eval.cpp
  pipeline/planes/test_planes.cpp
  pipeline/room/test_room.cpp
  pipeline/room/test_storey.cpp
  pipeline/room/test_storey_steps.cpp
  pipeline/occlusion/test_occlusion.cpp
  pipeline/openings/test_openings.cpp
  pipeline/reconstruct/test_inpaint.cpp
  pipeline/job/test_job_progress.cpp)
target_compile_definitions(roomtrace_unit_tests PRIVATE ${RT_TEST_DEFS})
target_include_directories(roomtrace_unit_tests PRIVATE ${LZF_INCLUDE_DIR})
target_link_libraries(roomtrace_unit_tests PRIVATE roomtrace_io roomtrace_preprocess roomtrace_synth roomtrace_eval roomtrace_planes roomtrace_room roomtrace_occlusion roomtrace_openings roomtrace_reconstruct roomtrace_job Eigen3::Eigen
  roomtrace_imageio GTest::gtest_main ${LZF_LIBRARY} opencv_core opencv_photo)
gtest_discover_tests(roomtrace_unit_tests DISCOVERY_TIMEOUT 60)

add_executable(roomtrace_cli_tests integration/test_cli.cpp)
target_compile_definitions(roomtrace_cli_tests PRIVATE ${RT_TEST_DEFS})
target_link_libraries(roomtrace_cli_tests PRIVATE roomtrace_core nlohmann_json::nlohmann_json GTest::gtest_main)
add_dependencies(roomtrace_cli_tests roomtrace)
gtest_discover_tests(roomtrace_cli_tests DISCOVERY_TIMEOUT 60)

# The atomic writer and its batch (a small target: no pipeline to build).
add_executable(roomtrace_atomic_tests pipeline/core/test_atomic_file.cpp)
target_link_libraries(roomtrace_atomic_tests PRIVATE roomtrace_core GTest::gtest_main)
gtest_discover_tests(roomtrace_atomic_tests DISCOVERY_TIMEOUT 60)

# Ingest (measures, frame, profile) and the default command on the real scans.
add_executable(roomtrace_ingest_tests pipeline/ingest/test_ingest.cpp pipeline/ingest/test_real_default.cpp)
target_compile_definitions(roomtrace_ingest_tests PRIVATE ${RT_TEST_DEFS})
target_link_libraries(roomtrace_ingest_tests PRIVATE roomtrace_ingest roomtrace_job Eigen3::Eigen nlohmann_json::nlohmann_json GTest::gtest_main)
gtest_discover_tests(roomtrace_ingest_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

# E57 reader/writer (its own binary: quick to rebuild, links only io and job).
add_executable(roomtrace_e57_tests pipeline/io/test_e57.cpp pipeline/io/test_e57_multiscan.cpp)
target_compile_definitions(roomtrace_e57_tests PRIVATE ${RT_TEST_DEFS})
target_link_libraries(roomtrace_e57_tests PRIVATE roomtrace_io roomtrace_synth roomtrace_job nlohmann_json::nlohmann_json GTest::gtest_main)
gtest_discover_tests(roomtrace_e57_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

find_package(LibArchive REQUIRED)
find_package(Boost 1.74 REQUIRED COMPONENTS system)
find_package(OpenSSL REQUIRED)
add_executable(roomtrace_server_tests integration/test_server.cpp server/test_router.cpp)
target_compile_definitions(roomtrace_server_tests PRIVATE ${RT_TEST_DEFS})
target_link_libraries(roomtrace_server_tests PRIVATE roomtrace_server roomtrace_core LibArchive::LibArchive OpenSSL::Crypto
  Boost::system Threads::Threads GTest::gtest_main)
add_dependencies(roomtrace_server_tests roomtrace)
gtest_discover_tests(roomtrace_server_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

# Several daemons on one PostgreSQL queue (each test starts its own cluster; skipped with a
# message when the PostgreSQL server binaries are absent).
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
add_executable(roomtrace_server_pg_tests integration/test_server_pg.cpp)
target_compile_definitions(roomtrace_server_pg_tests PRIVATE ${RT_TEST_DEFS})
target_link_libraries(roomtrace_server_pg_tests PRIVATE roomtrace_server roomtrace_core PkgConfig::LIBPQ OpenSSL::Crypto Boost::system Threads::Threads
  GTest::gtest_main)
add_dependencies(roomtrace_server_pg_tests roomtrace)
gtest_discover_tests(roomtrace_server_pg_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

find_package(assimp REQUIRED)
add_executable(roomtrace_export_tests integration/test_exports.cpp)
target_compile_definitions(roomtrace_export_tests PRIVATE ${RT_TEST_DEFS})
target_link_libraries(roomtrace_export_tests PRIVATE roomtrace_export nlohmann_json::nlohmann_json assimp::assimp GTest::gtest_main)
add_dependencies(roomtrace_export_tests roomtrace)
gtest_discover_tests(roomtrace_export_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

find_package(CGAL REQUIRED)
add_executable(roomtrace_ply_cgal_tests integration/test_ply_cgal.cpp)
target_compile_definitions(roomtrace_ply_cgal_tests PRIVATE ${RT_TEST_DEFS})
target_link_libraries(roomtrace_ply_cgal_tests PRIVATE roomtrace_io CGAL::CGAL GTest::gtest_main)
add_dependencies(roomtrace_ply_cgal_tests roomtrace)
gtest_discover_tests(roomtrace_ply_cgal_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# The dashboard in a real browser (Debian's chromium, playwright-core from tools/node_modules)
# against daemons on loopback; it prints "N passed, M failed".
find_program(NODE_PROGRAM node REQUIRED)
add_test(NAME dashboard_browser COMMAND ${NODE_PROGRAM} ${CMAKE_CURRENT_SOURCE_DIR}/integration/dashboard_test.cjs)
set_tests_properties(dashboard_browser PROPERTIES TIMEOUT 1500
  ENVIRONMENT "NODE_PATH=${PROJECT_SOURCE_DIR}/tools/node_modules;ROOMTRACE_BIN=${CMAKE_BINARY_DIR}/bin/roomtrace")

# The deploy files on this machine (no Docker engine, no Kubernetes): compose.yaml's topology
# run natively (a private PostgreSQL set up as its postgres service says, the two daemon services
# with the image's entrypoint and their environment and config), the k8s manifests against the
# daemon. Debian's python3 (python3-yaml); a cluster of its own each.
find_program(DEBIAN_PYTHON3 python3 HINTS /usr/bin NO_DEFAULT_PATH REQUIRED)
foreach(what compose k8s)
  add_test(NAME deploy_${what} COMMAND ${DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/deploy/test_deploy.py ${what} ${CMAKE_BINARY_DIR}/bin/roomtrace
           ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy_${what} PROPERTIES TIMEOUT 180)
endforeach()

# tools/instance_openings_eval.py's wall assignment (the ScanNet figures in the README use it).
add_test(NAME tools_instance_openings_eval COMMAND ${DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/tools/test_instance_openings_eval.py ${PROJECT_SOURCE_DIR})
set_tests_properties(tools_instance_openings_eval PROPERTIES TIMEOUT 60)
