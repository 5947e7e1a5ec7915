# An ERROR.LIB error record as a leg's SND_STATUS reports it (all zero: no error)
string severity   # "NONE" | "WARNING" | ... (hexotica.proto.Severity)
string code       # the ErrorCode name, e.g. "POS_OUT_OF_RNG" ("" if the number is unknown)
uint8 num         # the ErrorCode number
uint8 leg
uint8 angle       # joint index: 0 coxa, 1 femur, 2 tibia
bool is_new     # not yet reported over the bus (ErrorRecord.new; "new" is a C++ keyword)
