# Decentralized Environmental Notification Message (ETSI EN 302 637-3) in SI units.

uint8 CAUSE_CODE_COLLISION_RISK = 97
uint8 SUB_CAUSE_CODE_LONGITUDINAL_COLLISION_RISK = 1
uint8 SUB_CAUSE_CODE_CROSSING_COLLISION_RISK = 2
uint8 SUB_CAUSE_CODE_LATERAL_COLLISION_RISK = 3
int8 TERMINATION_NONE = -1
int8 TERMINATION_IS_CANCELLATION = 0
int8 TERMINATION_IS_NEGATION = 1

std_msgs/Header header           # stamp: time this DENM was sent
uint32 station_id                # sender
uint32 originating_station_id    # actionID = (originating_station_id, sequence_number)
uint16 sequence_number
builtin_interfaces/Time detection_time
builtin_interfaces/Time reference_time
int8 termination
uint8 station_type
float64 event_latitude_deg
float64 event_longitude_deg
uint8 cause_code
uint8 sub_cause_code
float64 validity_duration_s
float64 transmission_interval_s
