# One object instance of a packing case, with its six principal-view heightmaps.
# Units: metres, cubic metres. The views are taken in the object's canonical frame
# (stable resting pose, lowest point at z = 0, bounding box centred at x = y = 0),
# scaled by `scale`.

uint32 object_id                # instance id within the case
string name                     # model name, e.g. "ycb/024_bowl"
string mesh_path                # canonical mesh file the instance is made from
float64 scale                   # uniform scale applied to the canonical mesh
float64 volume                  # m^3, of the scaled instance
geometry_msgs/Vector3 size      # m, bounding-box extents (x, y, z) of the scaled instance
# Six principal-view heightmaps, encoding 32FC1, values in metres (depth of the
# surface seen from each side), in this order: front, rear, left, right, top, bottom.
sensor_msgs/Image[] views
# m, centre of mass of the scaled instance in its canonical frame (the worker needs it
# for the static-stability test)
geometry_msgs/Point center_of_mass
# "easy" or "hard": the pool's shape rule (bounding-box fill, convexity, thinness; packing_sim.object_sets),
# which the manager's number of candidates reads (top_k_irregular); "" when not known (counts as easy)
string difficulty
