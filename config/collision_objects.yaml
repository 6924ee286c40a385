# Plan with the objects' collision shapes (README, the learned worker): the object top/bottom heightmaps of
# the convex parts physics collides instead of the visual mesh; the box scan stays visual (what a depth
# camera sees). config/collision_geometry.yaml switches the scan too.
# `packing benchmark|plan --config config/collision_objects.yaml ...`
heightmaps:
  object_geometry: collision
