# Simulated ground truth recorded beside the sensors in scenario bags.
std_msgs/Header header
string track_id
float64 s_m                      # true track position of the front
float64 speed_mps
float64 acceleration_mps2
float64 gap_m                    # true gap: my front to the leader's rear (NaN: none)
bool warning_condition           # eq. 3 has become true on the true state (latched)
bool braking                     # the driver has applied service braking
