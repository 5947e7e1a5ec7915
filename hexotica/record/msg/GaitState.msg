# /hexotica/state: the gait and the master at one gait tick (one per Snapshot)
std_msgs/Header header
float64 t                 # s since the robot started (the stamp, unrounded)
string gait               # "tripod" | "ripple" | "wave"
bool walking
float64 speed             # the gait's stance speed scale, mm/s
uint32 steps              # gait steps completed
uint32 cycles             # gait cycles completed
float64 lateness_p99_ms   # the gait handler's wake-up lateness, p99 (NaN: not known yet)
