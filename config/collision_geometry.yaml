# Heightmaps of what physics collides: `packing benchmark|plan --config config/collision_geometry.yaml ...`.
# The box scan ray casts each object's convex collision parts and the object top/bottom heightmaps are
# taken of them (the defaults use the visual meshes; see README "What the heightmaps cannot show").
sim:
  scan_geometry: collision
heightmaps:
  object_geometry: collision
