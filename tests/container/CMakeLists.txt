# The container smoke test (labels "container" and "slow"): builds the
# Dockerfile with buildah from debootstrap-made bookworm images and checks the
# running image (tests/container/smoke.sh). It builds the whole project inside
# the image, so it runs only when EFEPLAN_CONTAINER_TEST=1 or CI=true is set
# for ctest, and is reported as skipped otherwise. It runs alone (RUN_SERIAL)
# so that its compile does not slow the timing-sensitive tests.
add_test(NAME container_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/smoke.sh --ctest)
set_tests_properties(container_smoke PROPERTIES
  LABELS "container;slow"
  TIMEOUT 3600
  RUN_SERIAL TRUE
  SKIP_RETURN_CODE 77)
