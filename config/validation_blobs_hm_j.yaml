# config/validation_blobs.yaml (random_urdfs blobs 060-199, collision-shape object heightmaps) with hm-contact
# on hm-j's proposals (config/contact_proposed_by_hm_j.yaml): that teacher's labels and checks on those shapes.
pool:
  sources: [random_urdfs]
  random_urdfs_skip: 60
  pybullet_random_urdfs: 140
heightmaps:
  object_geometry: collision
heuristics:
  contact_proposer: hm-j
