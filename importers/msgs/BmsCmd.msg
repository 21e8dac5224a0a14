# unitree_legged_msgs/BmsCmd — from unitreerobotics/unitree_ros_to_real, unitree_legged_msgs/msg/BmsCmd.msg
uint8 off
uint8[3] reserve
