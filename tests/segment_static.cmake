# arteria-segment --static S --seed x,y,z (issue 6): the template is the lumen grown from a seed
# in a static 3D image. End to end on the phantom (its frame 0 as the static image), scored by
# tests/segment_accuracy.py against the truth; and the static mode's bad input.
# Bounds: measured values (docs/segmentation_static.md) rounded up, so a regression fails; the
# targets of issue 6 are those of tests/segment.cmake.
set(seg_static ${ARTERIA_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/segment_static.py ${CMAKE_BINARY_DIR}/bin
    ${PROJECT_SOURCE_DIR})
# 48x48x32 at 1.5x1.5x3 mm, 8 frames, the phantom's defaults otherwise. Measured (2026-12-23):
# label Dice 0.986, static mesh 0.287 mm, all frames 0.144 mm (target 0.1, NOT reached), worst
# frame 1.17x the mean, amplitudes +7.3, +9.7, -0.9, +9.0% in regions 0-3 and +20.8% in the
# strapped region 4 at the tube's end (earlier 4-18% and 131%)
# (target 5%, NOT reached; the user-template path keeps the full motion, whose axial part
# slides the rim, docs/segmentation.md). Frame registration lambda 10 (before: 0.197 mm, 70%).
add_test(NAME segment_static_accuracy
  COMMAND ${seg_static} ${CMAKE_CURRENT_BINARY_DIR}/segment_static accuracy "{\"image\": {\"frames\": 8}}"
          --min-dice 0.98 --max-mesh-error 0.3
          -- --max-mean-error 0.2 --max-frame-ratio 1.5 --max-amplitude-error 0.3)
add_test(NAME segment_static_bad_input
  COMMAND ${seg_static} ${CMAKE_CURRENT_BINARY_DIR}/segment_static_bad bad)
set_tests_properties(segment_static_accuracy PROPERTIES TIMEOUT 300)
