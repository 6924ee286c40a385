# The held-out meshes (config/held_out_meshes.yaml) planned with the objects' collision shapes (as
# config/collision_objects.yaml; docs/learned_worker.md).
pool:
  sources: [random_urdfs]
  random_urdfs_skip: 200
  pybullet_random_urdfs: 40
heightmaps:
  object_geometry: collision
