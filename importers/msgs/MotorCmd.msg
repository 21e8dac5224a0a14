# unitree_legged_msgs/MotorCmd — from unitreerobotics/unitree_ros_to_real, unitree_legged_msgs/msg/MotorCmd.msg
uint8 mode
float32 q
float32 dq
float32 tau
float32 Kp
float32 Kd
uint32[3] reserve
