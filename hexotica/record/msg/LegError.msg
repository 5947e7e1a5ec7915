# /hexotica/errors: a leg's latched error changed (published on change only)
std_msgs/Header header
string leg           # "FRONT RIGHT"
ErrorRecord error
