"""Packing simulator and object library (ROS-free core plus a thin ROS node)."""
