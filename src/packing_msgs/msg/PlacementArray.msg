# The placements of a packing episode, in the order they were made.
# header.frame_id names the box frame (origin at the inner bottom corner, z up).

std_msgs/Header header
Placement[] placements
