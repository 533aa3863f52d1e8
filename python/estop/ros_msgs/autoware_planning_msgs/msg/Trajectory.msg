# autoware_planning_msgs/msg/Trajectory (Autoware's core messages, autoware_msgs), shipped with
# estop so that a bag recorded under Autoware can be read without Autoware's packages.
std_msgs/Header header
autoware_planning_msgs/TrajectoryPoint[] points
