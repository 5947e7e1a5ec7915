# One leg as the master sees it
string name          # "FRONT RIGHT"
uint8 slave          # bus address of its slave
uint8 leg            # local leg number on that slave
int8 via             # the via point last sent, 0..3 (-1: none yet)
string phase         # "idle" | "stance" | "swing" | "lifted"
bool in_position     # reported being at via
float64 alpha        # direction of travel last sent, rad
int32 speed          # foot speed of the last move, mm/s
ErrorRecord error    # the last error it reported
bool enabled         # false: out of service (lifted)
