"""Drivers: how a robot node reaches its body (the simulator, or a real robot).

The node never touches a body directly: it sends wheel rates or a body
velocity and reads the pose, the odometry and the battery through a
:class:`~cams.drivers.driver.Driver`. Drivers are plug-ins of the entry-point
group ``cams.drivers``; ``sim`` (:mod:`cams.drivers.sim`) is the default and
``ros2`` (:mod:`cams.drivers.ros2`) drives ROS 2 robots over rmw_zenoh.
"""
