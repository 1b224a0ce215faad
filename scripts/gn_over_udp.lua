-- tshark/Wireshark: dissect the UDP datagrams of the bridge's default medium (port 8947)
-- as GeoNetworking.  tshark -i lo -f "udp port 8947" -X lua_script:scripts/gn_over_udp.lua
DissectorTable.get("udp.port"):add(8947, Dissector.get("gnw"))
