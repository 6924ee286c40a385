# Packing suite configuration. Every key is optional; the values below are the
# built-in defaults. Lengths in metres, angles in radians.
box:
  length: 0.40
  width: 0.40
  height: 0.30
  resolution: 200          # box heightmap pixels along x (100 / 200 / 400)
sim:
  time_step: 0.004166666666666667
  release_clearance: 0.004
  max_settle_time: 2.0
  min_settle_time: 0.1
  linear_speed_threshold: 0.01
  angular_speed_threshold: 0.05
  position_tolerance: 0.02  # stability: settled within 2 cm ...
  angle_tolerance: 0.5235987755982988  # ... and pi/6 of the planned pose
  lateral_friction: 0.6
  object_density: 500.0
  freeze_settled: true
  inside_tolerance: 0.003  # m: packed = settled mesh inside floor, walls and lid within this
  scan_geometry: visual  # the box scan ray casts visual meshes, or "collision": the convex parts physics collides
pool:
  sources: [ycb, pybullet]  # also: random_urdfs (the pybullet blobs without the toys)
  min_largest_side: 0.07   # leave out dice, marbles, nuts, small fruit and balls
  pybullet_random_urdfs: 60
  random_urdfs_skip: 0     # random_urdfs folders passed over first (config/held_out_meshes.yaml: 200)
  random_urdf_scale: 1.6   # random_urdfs blobs enlarged to YCB-like sizes
  easy_min_bbox_fill: 0.45
  easy_min_convexity: 0.85
  easy_min_thinness: 0.15
  easy_min_volume: 0.0002  # m^3: the easy set leaves out easy shapes under 0.2 L
  max_faces: 4000          # canonical meshes decimated to about this many faces
  decomposition_max_hulls: 16
  decomposition_resolution: 50000
  convex_enough: 0.92
  excluded: []
  included: []             # model names: when given, the pool is these alone (config/held_out_pool.yaml)
orientations:
  roll_pitch_interval: 1.5707963267948966  # pi/2 (pi/4 supported)
  yaw_interval: 1.5707963267948966
objective:
  alpha: 0.75
  beta: 0.25
  gamma: 0.25
heightmaps:
  height_quantum: 0.001
  object_geometry: visual  # object top/bottom heightmaps of the visual mesh, or "collision" (its convex parts)
heuristics:
  hm_resolution: 100
  hm_tie_break: 0.01
  hm_lid_margin: 0.0        # m: HM keeps planned tops this far below the lid
  stable_contact_tolerance: 0.002
  stable_max_candidates: 300
  stable_min_support: 3
  stable_min_tilt: 0.2      # rad of tilt before the centre of mass leaves the support
  contact_candidates: 64    # hm-contact re-ranks this many of HM's best candidates
  contact_weight: 2.0       # hm-contact: HM score minus this times the side contact
  contact_proposer: hm      # hm-contact re-ranks the best of this ranking: hm or hm-j (J's C and P after placement)
  objective_candidates: 0   # hm-j keeps this many of its best candidates to label (0: all)
  teacher_candidates: 32    # HM-ranked candidates hm-check / hm-settled try in physics
  bestfit_candidates: 10    # objects (largest bounding box first) the bestfit sequence teacher scores
  bestfit_tolerance: 0.0    # ratios within this fraction of the best tie; the largest mesh volume goes first
  bestfit_late_candidates: 0  # candidates once the box is bestfit_late_fill full (0: bestfit_candidates throughout)
  bestfit_late_fill: 0.5    # mean box height / box height from which bestfit_late_candidates apply
  bestfit_volume_exponent: 1.0  # voids per unit of volume**p (1: the ratio; 0: absolute voids)
  bestfit_checks: 5         # bestfit-check: best-scored objects whose HM placement is tried in physics
  manager_volume_bias: 1.0  # sp: added to the network's score per e-fold of a candidate's volume (0: the network's order)
  worker_candidates: 0      # pp re-ranks at most this many of HM's best candidates (0: as many as it was trained on)
cases:
  items: 50
  scale_min: 0.8
  scale_max: 1.2
  test_fraction: 0.3
limits:  # what one request may ask for; larger requests are refused with a message
  max_items: 200
  min_scale: 0.01
  max_scale: 10.0
  max_mesh_file_mb: 64.0
  max_mesh_faces: 1000000
  max_image_pixels: 1000000
top_k: 20
top_k_irregular: 30  # K while most remaining objects are hard-shaped; 0: top_k always (config/fixed_k.yaml)
