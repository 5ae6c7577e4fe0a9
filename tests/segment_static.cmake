# arteria-segment --static S --seed x,y,z (issue 6): the template is the lumen grown from a seed
# in a static 3D image. End to end on the phantom (its frame 0 as the static image), scored by
# tests/segment_accuracy.py against the truth; and the static mode's bad input.
# Bounds: measured values (docs/segmentation_static.md) rounded up, so a regression fails; the
# targets of issue 6 are those of tests/segment.cmake.
set(seg_static ${ARTERIA_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/segment_static.py ${CMAKE_BINARY_DIR}/bin
    ${PROJECT_SOURCE_DIR})
# 48x48x32 at 1.5x1.5x3 mm, 8 frames, the phantom's defaults otherwise. Measured: label Dice 0.987,
# static mesh 0.265 mm, all frames 0.169 mm (target 0.1, NOT reached), worst frame 1.16x the mean,
# amplitudes 4-18% off in regions 0-3 and 131% in the strapped region 4 at the tube's end
# (target 5%, NOT reached; the user-template path keeps the full motion, whose axial part
# slides the rim, docs/segmentation.md). Frame registration lambda 10 (before: 0.197 mm, 70%).
add_test(NAME segment_static_accuracy
  COMMAND ${seg_static} ${CMAKE_CURRENT_BINARY_DIR}/segment_static accuracy "{\"image\": {\"frames\": 8}}"
          --min-dice 0.98 --max-mesh-error 0.3
          -- --max-mean-error 0.2 --max-frame-ratio 1.5 --max-amplitude-error 1.5)
add_test(NAME segment_static_bad_input
  COMMAND ${seg_static} ${CMAKE_CURRENT_BINARY_DIR}/segment_static_bad bad)
set_tests_properties(segment_static_accuracy PROPERTIES TIMEOUT 300)
