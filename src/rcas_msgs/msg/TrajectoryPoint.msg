# One point of a predicted trajectory, relative to the prediction start.
float64 t_s                      # time since the prediction start
float64 s_m                      # distance travelled since the prediction start
float64 speed_mps
