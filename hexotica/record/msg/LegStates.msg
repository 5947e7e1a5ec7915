# /hexotica/legs: every leg, in leg order (one per Snapshot)
std_msgs/Header header
LegState[] legs
