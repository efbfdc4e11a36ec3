# The browser preview's script: web/src/preview.js bundled with three.js into
# one classic script (build/web/preview.js) by esbuild, both from the npm
# registry into web/node_modules (scripts/install_web_deps.sh, which CI runs).
# persona-client embeds it with web/src/index.html.
#   PERSONA_WEB_PREVIEW=AUTO  build it when web/node_modules is installed
#                     ON    require it (CI), OFF  leave it out
# A client built without it says so when asked for a preview.
set(PERSONA_WEB_PREVIEW AUTO CACHE STRING "Build the browser preview into persona-client: AUTO, ON or OFF")
set(esbuild ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/.bin/esbuild)
set(three ${CMAKE_CURRENT_SOURCE_DIR}/node_modules/three/package.json)
set(have_web_deps OFF)
if(EXISTS ${esbuild} AND EXISTS ${three})
  set(have_web_deps ON)
endif()
if(PERSONA_WEB_PREVIEW STREQUAL "ON" AND NOT have_web_deps)
  message(FATAL_ERROR "PERSONA_WEB_PREVIEW=ON but web/node_modules lacks three or esbuild: run scripts/install_web_deps.sh")
endif()

set(PERSONA_HAS_WEB_PREVIEW OFF PARENT_SCOPE)
if(have_web_deps AND NOT PERSONA_WEB_PREVIEW STREQUAL "OFF")
  set(bundle ${PROJECT_BINARY_DIR}/web/preview.js)
  add_custom_command(
    OUTPUT ${bundle}
    COMMAND ${esbuild} ${CMAKE_CURRENT_SOURCE_DIR}/src/preview.js --bundle --minify --format=iife
            --target=es2020 --legal-comments=eof --log-level=warning --outfile=${bundle}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/preview.js ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    COMMENT "Bundling the browser preview with three.js"
    VERBATIM)
  add_custom_target(persona_web_preview DEPENDS ${bundle})
  set(PERSONA_HAS_WEB_PREVIEW ON PARENT_SCOPE)
  set(PERSONA_WEB_PREVIEW_BUNDLE ${bundle} PARENT_SCOPE)
  set(PERSONA_WEB_PREVIEW_PAGE ${CMAKE_CURRENT_SOURCE_DIR}/src/index.html PARENT_SCOPE)
  message(STATUS "persona-client embeds the browser preview (three.js from web/node_modules)")
else()
  message(STATUS "No browser preview in persona-client (web/node_modules not installed: scripts/install_web_deps.sh)")
endif()
