pool:
  sources: [random_urdfs]
  random_urdfs_skip: 60
  pybullet_random_urdfs: 140
heightmaps:
  object_geometry: collision
heuristics:
  contact_weight: 8.0
