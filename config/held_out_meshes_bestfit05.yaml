# The held-out meshes (config/held_out_meshes.yaml) with the sequence teacher `bestfit` at volume**0.5 (as
# config/bestfit_volume05.yaml): the teacher measured on the meshes no network saw (docs/learned_manager.md).
pool:
  sources: [random_urdfs]
  random_urdfs_skip: 200
  pybullet_random_urdfs: 40
heuristics:
  bestfit_candidates: 10
  bestfit_volume_exponent: 0.5
