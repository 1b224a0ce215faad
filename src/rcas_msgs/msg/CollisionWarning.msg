# Collision decision with every term of the trigger d_br + d_s + v*t_r >= d_g (eq. 3).

uint8 LEVEL_NONE = 0
uint8 LEVEL_CAUTION = 1
uint8 LEVEL_WARNING = 2
uint8 TYPE_NONE = 0
uint8 TYPE_REAR_END = 1
uint8 TYPE_HEAD_ON = 2
uint8 TYPE_FLANK = 3

std_msgs/Header header           # stamp: stamp of the state the decision is made on
uint8 level
uint8 collision_type
bool judged                      # false: the decision could not be made (degraded)
string status                    # why not judged, or a short reason
uint32 other_station_id          # 0 when there is no relevant tram
float64 gap_m                    # d_g: my front to the other's nearer end (NaN: none)
float64 braking_distance_m       # d_br
float64 reaction_distance_m      # v * t_r
float64 safety_margin_m          # d_s
float64 speed_mps                # v used in the decision
float64 reaction_time_s          # t_r
float64 lookahead_distance_m     # closing speed * one decision period: warn at the last
                                 # decision before eq. 3 holds, not the first after
float64 margin_m                 # d_g - (d_br + d_s + v*t_r + lookahead); <= 0 warns
float64 time_to_collision_s      # gap over closing speed (inf when not closing)
