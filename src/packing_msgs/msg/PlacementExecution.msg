# One planned placement as the simulated UR5 carried it out (executor_node).

uint32 step                     # the placement's step in the plan
uint32 object_id
bool reachable                  # every waypoint had an IK solution within tolerance
string unreachable              # when not reachable: the first waypoint without one
string skipped                  # why a reachable placement was not carried out (its path would collide)
string[] collisions             # e.g. "held object - object 4 (ycb/021_bleach_cleanser)", "arm - box wall 2"
float64 position_error          # m, settled vs planned pose of the canonical origin; NaN when not carried out
float64 angle_error             # rad, rotation between settled and planned orientation; NaN when not carried out
bool stable                     # inside the box and within the simulator's tolerances
bool inside_box
bool within_tolerance           # position and angle errors within the simulator's tolerances
float64 time                    # s of wall time
