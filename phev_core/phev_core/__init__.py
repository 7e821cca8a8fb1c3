"""phev_core: the plain-Python core of the PHEV discharge-strategy stack.

It knows nothing of ROS graphs: no module imports rclpy at import time (node_support, the
nodes' parameter and spin helpers, imports it inside the functions the nodes call). Trips
and their rosbag2 MCAP bags, scenarios, and the message type support needed to read and
write bags. The vehicle
parameters and the quasi-static powertrain model of the paper's Sec. 2 come here too.
"""
