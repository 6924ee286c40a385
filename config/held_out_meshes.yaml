# Meshes no learned policy here was trained on (README, the learned worker): 40 pybullet random_urdfs
# blobs after the first 200 folders (the default pool takes 000-059), without YCB or the toys.
# `packing benchmark --config config/held_out_meshes.yaml --set hard ...`
pool:
  sources: [random_urdfs]
  random_urdfs_skip: 200
  pybullet_random_urdfs: 40
