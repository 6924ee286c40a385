# config/held_out_pool.yaml planned on the objects' collision shapes (as config/collision_objects.yaml):
# HM on the heightmaps the learned worker sees (README, the learned worker, held-out pool objects).
pool:
  pybullet_random_urdfs: 0
  included:
    - ycb/003_cracker_box
    - ycb/006_mustard_bottle
    - ycb/017_orange
    - ycb/053_mini_soccer_ball
    - ycb/071_nine_hole_peg_test
    - pybullet/toy_cylinder
    - pybullet/mug
    - ycb/010_potted_meat_can
    - ycb/022_windex_bottle
    - ycb/028_skillet_lid
    - ycb/031_spoon
    - ycb/035_power_drill
    - ycb/040_large_marker
    - ycb/044_flat_screwdriver
    - ycb/051_large_clamp
    - ycb/063-a_marbles
    - ycb/065-e_cups
    - ycb/065-h_cups
    - ycb/070-a_colored_wood_blocks
    - ycb/073-e_lego_duplo
heightmaps:
  object_geometry: collision
