# unitree_legged_msgs/LowCmd — from unitreerobotics/unitree_ros_to_real, unitree_legged_msgs/msg/LowCmd.msg
# The first 12 motorCmd entries are in Unitree joint order; the motor applies tau + Kp (q - q_m) + Kd (dq - dq_m).
uint8[2] head
uint8 levelFlag
uint8 frameReserve
uint32[2] SN
uint32[2] version
uint16 bandWidth
MotorCmd[20] motorCmd
BmsCmd bms
uint8[40] wirelessRemote
uint32 reserve
uint32 crc
