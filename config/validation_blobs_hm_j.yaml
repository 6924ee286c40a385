# config/validation_blobs.yaml (random_urdfs blobs 060-199, collision-shape object heightmaps) with hm-contact
# on hm-j's proposals (config/contact_proposed_by_hm_j.yaml): that teacher's labels and checks on those shapes.
pool:
  sources: [random_urdfs]
  random_urdfs_skip: 60
  pybullet_random_urdfs: 139  # 060-199: 168 fails the mesh checks, and 140 would take 200, a held-out blob
heightmaps:
  object_geometry: collision
heuristics:
  contact_proposer: hm-j
