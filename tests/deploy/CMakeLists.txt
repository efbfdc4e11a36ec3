# Checks of the deployment files (Dockerfile, deploy/, docs/operations.md):
#   ctest -L deploy        static checks, promtool, and Prometheus scraping a
#                          generated page (no persona-server needed)
#   ctest -R deploy_prometheus_scrape$   (label integration) Prometheus
#                          scraping a real persona-server while audio streams
# All are scripts: Debian's python3 with python3-yaml and the prometheus
# package (promtool, prometheus), from scripts/packages/test.txt.

# Debian's interpreter on purpose: it has python3-yaml; a pyenv or venv
# python3 earlier on PATH may not.
set(PERSONA_DEPLOY_PYTHON /usr/bin/python3 CACHE FILEPATH "Python 3 with PyYAML for tests/deploy")
find_program(PERSONA_PROMTOOL promtool)
if(NOT PERSONA_PROMTOOL)
  # Still registered: they fail with "not found" rather than vanish.
  set(PERSONA_PROMTOOL promtool)
endif()

set(deploy_dir ${PROJECT_SOURCE_DIR}/deploy)
set(checks ${CMAKE_CURRENT_SOURCE_DIR}/deploy_checks.py)
set(scrape ${CMAKE_CURRENT_SOURCE_DIR}/prometheus_scrape_test.py)
# No __pycache__ in the source tree.
set(python_env PYTHONDONTWRITEBYTECODE=1 TEST_TMPDIR=${PROJECT_BINARY_DIR}/test_tmp)

# persona_deploy_test(<name> [LABELS ...] [TIMEOUT s] COMMAND ...)
function(persona_deploy_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "LABELS;COMMAND" ${ARGN})
  if(NOT ARG_LABELS)
    set(ARG_LABELS deploy)
  endif()
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_test(NAME ${name} COMMAND ${ARG_COMMAND} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES
    LABELS "${ARG_LABELS}" TIMEOUT ${ARG_TIMEOUT} SKIP_RETURN_CODE 77 ENVIRONMENT "${python_env}")
endfunction()

# Dockerfile runs scripts/install_deps.sh, scripts/build.sh and
# scripts/stage_runtime.sh, installs no package itself, copies what exists and
# ships the stage; package lists resolve in apt.
persona_deploy_test(deploy_dockerfile COMMAND ${PERSONA_DEPLOY_PYTHON} ${checks} dockerfile)
# Kustomize overlays cpu/gpu and the Envoy example: structure, probes on
# exposed ports, grace period >= preStop + drain deadline, HPA metric, flags
# the server defines, Envoy timeouts for hour-long streams.
persona_deploy_test(deploy_k8s COMMAND ${PERSONA_DEPLOY_PYTHON} ${checks} k8s)
# The same checks on the real Kustomize's output; skipped without kustomize
# or kubectl.
persona_deploy_test(deploy_k8s_kustomize COMMAND ${PERSONA_DEPLOY_PYTHON} ${checks} k8s --kustomize)
# Rules and dashboard read only docs/metrics.md's metrics and labels, and
# server/metrics.cc defines each.
persona_deploy_test(deploy_metric_names COMMAND ${PERSONA_DEPLOY_PYTHON} ${checks} metrics)
# Every YAML (multi-document), JSON and flag file under deploy/ parses.
persona_deploy_test(deploy_manifests_parse COMMAND ${PERSONA_DEPLOY_PYTHON} ${checks} manifests)
# docs/operations.md lists every server flag and every alert.
persona_deploy_test(deploy_operations_doc COMMAND ${PERSONA_DEPLOY_PYTHON} ${checks} docs)

persona_deploy_test(deploy_promtool_config
  COMMAND ${PERSONA_PROMTOOL} check config ${deploy_dir}/prometheus/prometheus.yml)
persona_deploy_test(deploy_promtool_rules
  COMMAND ${PERSONA_PROMTOOL} check rules
    ${deploy_dir}/prometheus/rules/recording.yml ${deploy_dir}/prometheus/rules/alerts.yml)
persona_deploy_test(deploy_promtool_test_rules
  COMMAND ${PERSONA_PROMTOOL} test rules ${deploy_dir}/prometheus/tests/rules_test.yml)

# The runtime image's files (scripts/stage_runtime.sh) alone with glibc run
# every executable with all symbols bound and serve a Generate call, within
# the image's size budget. Skips without user namespaces.
persona_deploy_test(deploy_runtime_closure TIMEOUT 900
  COMMAND ${PERSONA_DEPLOY_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/runtime_closure_test.py
    --bin-dir ${PROJECT_BINARY_DIR}/bin)

# Real Prometheus, generated /metrics page: scrape, quantile query, every
# recording rule and dashboard query.
persona_deploy_test(deploy_prometheus_scrape_fake
  COMMAND ${PERSONA_DEPLOY_PYTHON} ${scrape} --fake-metrics)
# Real Prometheus scraping a real persona-server while persona-client streams
# audio. Skips only when persona-server is not built.
persona_deploy_test(deploy_prometheus_scrape LABELS integration TIMEOUT 1800
  COMMAND ${PERSONA_DEPLOY_PYTHON} ${scrape} --bin-dir ${PROJECT_BINARY_DIR}/bin)
