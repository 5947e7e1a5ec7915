# /hexotica/sim: what only a simulation knows, besides the true pose and feet (one per Snapshot)
std_msgs/Header header
bool[] on_ground         # per leg, in leg order
float64 stability_margin # m; negative: the body would have tipped over
