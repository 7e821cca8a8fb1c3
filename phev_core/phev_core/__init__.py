"""phev_core: the plain-Python core of the PHEV discharge-strategy stack.

It knows nothing of ROS graphs (no rclpy): trips and their rosbag2 MCAP bags,
scenarios, and the message type support needed to read and write bags. The vehicle
parameters and the quasi-static powertrain model of the paper's Sec. 2 come here too.
"""
