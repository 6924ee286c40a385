# The wider training pool of config/wide_pool.yaml (the default pool with blobs 000-199, none of the held-out
# 200-239) on collision-shape object heightmaps, as the shipped worker plans: for a worker fine-tuned on more
# blob shapes (docs/learned_worker.md, "More blob shapes for the worker").
# `packing label|train worker --config ... / --packing-config config/wide_pool_collision.yaml`
pool:
  pybullet_random_urdfs: 199
heightmaps:
  object_geometry: collision
