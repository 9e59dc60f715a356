"""The fault lab of the mesh benches: hosts as network namespaces (`netns`), links shaped
in user space (`shaper`, its model and flags in `shaping`)."""
