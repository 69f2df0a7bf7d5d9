# planner: two libraries, reconstruction (silhouettes, voxel colouring, mesh) and nga
# (the Natural Grasping Axis planner). nga does not depend on reconstruction: it takes any mesh.
add_subdirectory(mesh)
add_subdirectory(reconstruction)
add_subdirectory(nga)
