# Collision node -> V2X bridge: raise, update or clear a DENM event.
std_msgs/Header header
bool active                      # true: raise/update; false: cancel the event
uint8 cause_code
uint8 sub_cause_code
uint32 other_station_id          # the tram the risk is about
float64 event_latitude_deg
float64 event_longitude_deg
float64 validity_duration_s
