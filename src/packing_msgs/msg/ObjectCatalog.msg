# The objects of one packing case, each with its principal-view heightmaps.
# header.frame_id names the box frame (origin at the inner bottom corner, x along
# the box length, y along its width, z up); header.stamp is when the case was made.

std_msgs/Header header
ObjectViews[] objects
