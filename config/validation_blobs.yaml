# Validation shapes for the shipped worker: the pybullet random_urdfs blobs 060-199, which neither the default
# pool (000-059) nor the held-out test folder (200-239, config/held_out_meshes.yaml) holds, on collision-shape
# object heightmaps. For choosing among worker variants on new shapes without the test folder; training seeds only.
# `packing label|benchmark --config config/validation_blobs.yaml --split train --seed 8100 ...`
pool:
  sources: [random_urdfs]
  random_urdfs_skip: 60
  pybullet_random_urdfs: 139  # 060-199: 168 fails the mesh checks, and 140 would take 200, a held-out blob
heightmaps:
  object_geometry: collision
