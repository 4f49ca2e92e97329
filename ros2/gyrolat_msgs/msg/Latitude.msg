# gyrolatd's latitude report (its socket's LATITUDE line), as gyrolat-ros2 publishes it on
# gyrolat/latitude. A number the report has as null is NaN; a text it has as null is "".

# stamp: the report's time; frame_id: the IMU's frame (imu_link).
std_msgs/Header header
# no_data, moving, converging, converged or fault.
string status
# The latitude and its 1-sigma, degrees; the sigma that more averaging can reach at best.
float64 latitude_deg
float64 sigma_deg
float64 sigma_floor_deg
# Why it is converged: "target" (sigma reached [convergence] target), "floor" (at the floor),
# "" if it is not.
string converged_by
# The true heading of the IMU's x axis, 0 to 360 degrees, and its 1-sigma.
float64 heading_deg
float64 heading_sigma_deg
# Still positions combined into the estimate; 0 without one.
uint8 positions
# What would make it better (a turn to make), or "".
string advice
