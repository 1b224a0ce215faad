# Predicted maximal service braking from the current state (rcas_braking output).
std_msgs/Header header           # stamp: stamp of the TramState it starts from
string tram_type
float64 initial_speed_mps
float64 stopping_distance_m      # d_br: distance until standstill
float64 stopping_time_s
float64 stopping_distance_upper_m  # conservative bound: speed + k sigma, mass + tolerance, low adhesion
float64 initial_torque_nm        # motor torque assumed when braking starts
float64 grade_ahead              # grade at the start (rise over run, + uphill)
TrajectoryPoint[] trajectory     # from t = 0 until standstill
bool valid
string status                    # why not valid (empty when valid)
