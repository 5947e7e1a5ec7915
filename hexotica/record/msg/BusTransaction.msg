# /hexotica/transactions: one bus transaction as the master saw it
std_msgs/Header header   # stamp: when the request was made
float64 t                # the same, s since the robot started (unrounded)
uint8 addr               # slave address (0: broadcast)
string request_type      # "MoveLeg", "ReqStatus", ...
string request           # the request's fields as JSON, e.g. {"leg": 1, "via": 2, "speed": 100}
uint8[] request_frame    # the request as PROTOCOL.md wire bytes (seq 0)
string reply_type        # "Ack", "Nak", "SndStatus"; "" if no reply came
string reply             # the reply's fields as JSON ("" if none)
uint8[] reply_frame      # the reply as wire bytes (seq 0; empty if none or not encodable)
uint8 attempts           # copies sent (1: no retry)
bool timeout             # no reply after every attempt (a broadcast expects none)
bool nak                 # the reply was a NAK
float64 rtt              # s, first write to reply (NaN without one)
