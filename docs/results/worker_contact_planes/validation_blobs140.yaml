# The validation-blob config as it was for every seed-8100 / 8200 run of docs/learned_worker.md until 2026-12-24
# late: 140 passing random_urdfs from 060 on, which (168 failing the mesh checks) took 200, one of the held-out
# blobs. config/validation_blobs.yaml now takes 139 (060-199). This file reproduces those runs' cases.
pool:
  sources: [random_urdfs]
  random_urdfs_skip: 60
  pybullet_random_urdfs: 140
heightmaps:
  object_geometry: collision
