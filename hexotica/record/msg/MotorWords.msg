# /hexotica/motor_words: the last motor command word of each joint (simulation)
std_msgs/Header header
string[] name            # the joint names of /joint_states
uint8[] word             # 0..255
