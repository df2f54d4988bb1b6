"""bpy-free domain code: spec, layouts, bar geometry, ground truth, benchmarks."""
