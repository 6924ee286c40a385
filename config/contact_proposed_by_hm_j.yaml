# hm-contact on hm-j's proposals, on collision-shape object heightmaps: side contact re-ranks the 64 best
# placements by J's C and P after placement (hm-j) instead of HM's 64 best (docs/learned_worker.md,
# "A teacher with more room on blobs"). `packing benchmark|label --config config/contact_proposed_by_hm_j.yaml
# --methods bbox+hm-contact ...`
heightmaps:
  object_geometry: collision
heuristics:
  contact_proposer: hm-j
