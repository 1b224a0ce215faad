# Own tram's motion estimate on the track map (rcas_estimator output).
# s is measured along track_id from the track's first vertex; it refers to the
# tram's front (ETSI reference position: centre of the vehicle's front side).

std_msgs/Header header           # stamp: time of the estimate; frame_id: map name
uint32 station_id
string track_id                  # map id of the track the estimate is on
string map_digest                # TrackMap.digest of the estimator's map: braking and collision
                                 # judge no state made on another map than theirs
float64 s_m                      # track position of the front
float64 speed_mps                # longitudinal speed, positive in the driving direction
float64 acceleration_mps2
float64[9] covariance            # row-major covariance of [s, v, a] (m^2, (m/s)^2, (m/s^2)^2)
float64 latitude_deg             # WGS84 position of the front
float64 longitude_deg
float64 heading_deg              # driving direction, clockwise from north
int8 direction                   # +1: driving towards increasing s, -1: towards decreasing s
float64 branch_probability       # share of the best track hypothesis (1: no competing branch)
uint8 hypotheses                 # track/branch hypotheses alive
TrackPlace[] alternatives        # the other places the hypotheses put the tram, most probable first
                                 # (branch unresolved: collision judges each path)
bool valid                       # false: do not judge from this estimate
string status                    # why not valid, or what limits it (empty: nothing)
