# unitree_legged_msgs/IMU — from unitreerobotics/unitree_ros_to_real, unitree_legged_msgs/msg/IMU.msg
# (legged_sdk 3.x; the SDK's comm.h documents quaternion as (w, x, y, z), normalised)
float32[4] quaternion
float32[3] gyroscope
float32[3] accelerometer
float32[3] rpy
int8 temperature
