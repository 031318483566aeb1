# web/: the try-on page (DESIGN.md), bundled by web/build.mjs with Node from the npm
# packages that package-lock.json pins (deploy/install-deps.sh runs `npm ci` here). The
# output, ${VTON_WEB_DIR}, is what vton-server serves at / by default.
find_program(VTON_NODE node REQUIRED)
if(NOT EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/node_modules")
  message(FATAL_ERROR "web/node_modules is missing: run deploy/install-deps.sh (it runs npm ci in web/)")
endif()
file(GLOB_RECURSE VTON_WEB_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*")
add_custom_command(OUTPUT "${VTON_WEB_DIR}/index.html"
  COMMAND "${VTON_NODE}" "${CMAKE_CURRENT_SOURCE_DIR}/build.mjs" --out "${VTON_WEB_DIR}"
  DEPENDS ${VTON_WEB_SOURCES} "${CMAKE_CURRENT_SOURCE_DIR}/build.mjs" "${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json"
          "${PROJECT_SOURCE_DIR}/proto/vton/v1/tryon.proto"
  COMMENT "web: bundling the try-on page into ${VTON_WEB_DIR}"
  VERBATIM)
add_custom_target(vton_web ALL DEPENDS "${VTON_WEB_DIR}/index.html")
