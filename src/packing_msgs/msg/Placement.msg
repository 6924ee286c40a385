# One placement decision and, once simulated, what the physics made of it.
# Poses are in the box frame (origin at the inner bottom corner of the box, x along
# its length, y along its width, z up, metres) and give the pose of the object's
# canonical frame: a canonical point v maps to position + R(orientation) * (scale * v).

uint32 object_id                # instance id within the case
string object_name              # model name, e.g. "ycb/024_bowl"
string mesh_path                # canonical mesh file the instance is made from
float64 scale                   # uniform scale applied to the canonical mesh
geometry_msgs/Pose pose         # planned pose, box frame, canonical origin
uint32 orientation_index        # index into the planner's candidate orientations
float64 score                   # the placement policy's score of this choice
bool stable                     # settled within the position and angle tolerances
bool inside_box                 # settled mesh inside the box (walls, floor, lid) within sim.inside_tolerance
geometry_msgs/Pose settled_pose # pose after settling, box frame, canonical origin
float64 planning_time           # s, sequence + placement decision time (no physics)
