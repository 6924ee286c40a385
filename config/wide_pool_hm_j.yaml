# config/wide_pool_collision.yaml (the default pool with blobs 000-199, collision-shape object heightmaps) with
# hm-contact on hm-j's proposals: the packing config of a worker trained on labels of config/contact_proposed_by_hm_j.yaml
# and config/validation_blobs_hm_j.yaml together (its objects are all in this pool).
pool:
  pybullet_random_urdfs: 199
heightmaps:
  object_geometry: collision
heuristics:
  contact_proposer: hm-j
