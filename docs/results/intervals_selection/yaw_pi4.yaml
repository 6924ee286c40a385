orientations:
  yaw_interval: 0.7853981633974483  # pi/4
