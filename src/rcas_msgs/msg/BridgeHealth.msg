# The V2X bridge's health, published at 1 Hz on v2x/health. The topic's QoS asserts the
# bridge's liveliness (MANUAL_BY_TOPIC, lease rcas_common.ros.LIVELINESS_LEASE_S) from a
# 0.1 s wall-clock timer of the bridge: a crashed or hung bridge is noticed by its subscribers when
# the lease runs out, whether or not a frame was due.
std_msgs/Header header
uint32 station_id
string medium                  # udp on 127.0.0.1, ethernet on eth1, dds
string security                # strict/permissive/off and the trust store
bool radio_ok                  # frames can be sent and received
string status                  # what is wrong ('' when nothing)
uint64 frames_sent
uint64 frames_received         # off the medium, before any check
uint64 frames_rejected         # malformed, unverified, too old, from the future
uint64 frames_dropped          # flood control: above a source's rate, queue full, superseded
uint64 send_errors
uint64 callback_errors
uint32 stations_heard
