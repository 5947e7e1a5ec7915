# /hexotica/sim: what only a simulation knows, besides the true pose and feet (one per Snapshot)
std_msgs/Header header
bool[] on_ground         # per leg, in leg order
float64 stability_margin # m; negative: the body would have tipped over
# with --physics (physics true), the physical body: its height (m), roll and pitch (rad), each
# stance foot's slip (m/s, NaN for a foot in the air) and whether the body touches the floor;
# on_ground then is the feet touching the floor. Without physics: false, NaN, empty, false
bool physics
float64 height
float64 roll
float64 pitch
float64[] slip
bool body_on_floor
