# Cooperative Awareness Message (ETSI EN 302 637-2) in SI units.
# Field names follow the ETSI data elements; the bridge converts to/from the
# ETSI integer encodings.

uint8 STATION_TYPE_TRAM = 11
uint8 VEHICLE_ROLE_PUBLIC_TRANSPORT = 1

std_msgs/Header header           # stamp: generation time (UTC)
uint32 station_id
uint8 station_type
uint16 generation_delta_time     # TimestampIts mod 65536, as on the wire
float64 latitude_deg             # reference position: centre of the front side
float64 longitude_deg
float64 altitude_m               # NaN: unavailable
float64 position_confidence_m    # 95 % bound, semi-major axis; NaN: unavailable
float64 heading_deg              # clockwise from north; NaN: unavailable
float64 speed_mps
float64 speed_confidence_mps     # 95 % bound; NaN: unavailable
float64 longitudinal_acceleration_mps2
float64 vehicle_length_m
float64 vehicle_width_m
uint8 vehicle_role

# What the receiving bridge could check (rcas_v2x_bridge.guard).
uint8 SECURITY_OFF = 0           # not checked (security: off, e.g. a replay of unsigned frames)
uint8 SECURITY_VERIFIED = 1      # signature and certificate chain to the trust store checked
uint8 SECURITY_UNVERIFIED = 2    # security: permissive, and the check failed: never warns alone
uint8 security
string misbehaviour              # why this station is flagged (TR 103 460 checks); '' if not
