find_package(Boost 1.74 REQUIRED COMPONENTS system)
find_package(prometheus-cpp REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(LibArchive REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)  # libpq-dev: the PostgreSQL job store

# The dashboard: web/ plus three.js from web/node_modules (npm ci, pinned by
# web/package-lock.json), embedded into the binary by roomtrace_ui_embed.
set(RT_WEB ${PROJECT_SOURCE_DIR}/web)
set(RT_THREE ${RT_WEB}/node_modules/three)
if(NOT EXISTS ${RT_THREE}/package.json)
  message(FATAL_ERROR "web/node_modules/three is missing: the dashboard embeds three.js from npm. "
                      "Run deploy/install-deps.sh (or: npm ci --prefix web) and configure again.")
endif()
file(READ ${RT_THREE}/package.json three_pkg)
string(JSON RT_THREE_VERSION GET "${three_pkg}" version)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${RT_THREE}/package.json ${RT_WEB}/package-lock.json)
set(vendor /ui/vendor/three-${RT_THREE_VERSION})
set(manifest "")
set(ui_deps "")
file(GLOB web_files CONFIGURE_DEPENDS ${RT_WEB}/*.html ${RT_WEB}/*.js ${RT_WEB}/*.css ${RT_WEB}/*.svg)
foreach(f ${web_files})
  get_filename_component(name ${f} NAME)
  get_filename_component(ext ${f} LAST_EXT)
  if(ext STREQUAL ".html")
    set(ct "text/html; charset=utf-8")
  elseif(ext STREQUAL ".js")
    set(ct "text/javascript; charset=utf-8")
  elseif(ext STREQUAL ".css")
    set(ct "text/css; charset=utf-8")
  else()
    set(ct "image/svg+xml")
  endif()
  string(APPEND manifest "/ui/${name}\t${f}\t${ct}\trevalidate\t${vendor}\n")
  list(APPEND ui_deps ${f})
endforeach()
# three.js ships no minified module build since r17x; gzip does most of that work.
foreach(entry "build/three.module.js|-" "build/three.core.js|-" "examples/jsm/loaders/GLTFLoader.js|../../.."
        "examples/jsm/utils/BufferGeometryUtils.js|../../.." "examples/jsm/utils/SkeletonUtils.js|../../.."
        "examples/jsm/controls/OrbitControls.js|../../..")
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 rel)
  list(GET parts 1 imp)
  string(APPEND manifest "${vendor}/${rel}\t${RT_THREE}/${rel}\ttext/javascript; charset=utf-8\timmutable\t${imp}\n")
  list(APPEND ui_deps ${RT_THREE}/${rel})
endforeach()
set(RT_UI_MANIFEST ${CMAKE_CURRENT_BINARY_DIR}/ui_manifest.tsv)
file(GENERATE OUTPUT ${RT_UI_MANIFEST} CONTENT "${manifest}")
set(RT_UI_CPP ${CMAKE_CURRENT_BINARY_DIR}/ui_assets.cpp)
add_executable(roomtrace_ui_embed ui_embed.cpp)
target_link_libraries(roomtrace_ui_embed PRIVATE ZLIB::ZLIB)
add_custom_command(OUTPUT ${RT_UI_CPP}
  COMMAND roomtrace_ui_embed ${RT_UI_CPP} ${RT_UI_MANIFEST}
  DEPENDS roomtrace_ui_embed ${RT_UI_MANIFEST} ${ui_deps}
  COMMENT "Embedding the dashboard (three.js ${RT_THREE_VERSION})")
add_library(roomtrace_ui_assets STATIC ${RT_UI_CPP})
target_include_directories(roomtrace_ui_assets PRIVATE ${PROJECT_SOURCE_DIR})

add_library(roomtrace_server STATIC config.cpp store.cpp store_pg.cpp metrics.cpp runner.cpp bundle.cpp router.cpp callbacks.cpp http_server.cpp ui.cpp)
target_link_libraries(roomtrace_server PUBLIC roomtrace_core PRIVATE roomtrace_job roomtrace_schemas roomtrace_ui_assets Boost::system prometheus-cpp::core
  OpenSSL::SSL OpenSSL::Crypto SQLite::SQLite3 PkgConfig::LIBPQ LibArchive::LibArchive Threads::Threads)
