"""ROS 2 adapters: the manager and worker nodes, remote clients, bringup, call/echo tools."""
