# /hexotica/bus: the master's transaction counters so far (one per Snapshot)
std_msgs/Header header
uint64 requests
uint64 replies
uint64 retries
uint64 timeouts
uint64 naks
uint64 unreachable
uint64 broadcasts
float64 rtt_p50_ms   # NaN: no round trip measured yet
float64 rtt_p99_ms
