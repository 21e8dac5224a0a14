# unitree_legged_msgs/MotorState — from unitreerobotics/unitree_ros_to_real, unitree_legged_msgs/msg/MotorState.msg
uint8 mode
float32 q
float32 dq
float32 ddq
float32 tauEst
float32 q_raw
float32 dq_raw
float32 ddq_raw
int8 temperature
uint32[2] reserve
