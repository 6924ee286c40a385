# A wider training pool (docs/learned_manager.md): the default pool with 199 pybullet random_urdfs blobs
# instead of 60 (folders 000-199: folder 168 is broken in pybullet_data and skipped, and the pool takes blobs
# until it has enough), none of the held-out ones (200-239, config/held_out_meshes.yaml), and the sequence
# teacher `bestfit` at volume**0.5 (as config/bestfit_volume05.yaml).
# `packing label|benchmark --config config/wide_pool.yaml --split train ...`
pool:
  pybullet_random_urdfs: 199
heuristics:
  bestfit_candidates: 10
  bestfit_volume_exponent: 0.5
