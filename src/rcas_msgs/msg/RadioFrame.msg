# One GeoNetworking packet as on the ITS-G5 channel: basic header first, no link
# layer (the bytes a bridge sends over UDP, raw Ethernet or, in a replay, DDS).
std_msgs/Header header           # stamp: time sent
uint8[] data
