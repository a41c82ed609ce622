"""ROS bags without ROS (the `rosbags` package): ROS 1 ``.bag``, ROS 2 folders (``.db3`` or
``.mcap``) and bare ``.mcap`` files. `read` turns odometry and camera topics into sequence
events, `write` writes estimates as ``geometry_msgs/PoseWithCovarianceStamped``, `replay`
is ``signloc localize --bag``."""
