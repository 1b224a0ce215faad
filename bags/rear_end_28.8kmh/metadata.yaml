rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 49600000000
  files:
  - duration:
      nanoseconds: 49600000000
    message_count: 1641
    path: rear_end_28.8kmh.mcap
    starting_time:
      nanoseconds_since_epoch: 1591000000000000000
  message_count: 1641
  relative_file_paths:
  - rear_end_28.8kmh.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1591000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 497
    topic_metadata:
      name: /tram_1/gnss/fix
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/NavSatFix
      type_description_hash: 
        RIHS01_62223ab3fe210a15976021da7afddc9e200dc9ec75231c1b6a557fc598a65404
  - message_count: 497
    topic_metadata:
      name: /tram_1/imu/data
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 497
    topic_metadata:
      name: /tram_1/truth/state
      offered_qos_profiles: []
      serialization_format: cdr
      type: rcas_msgs/msg/GroundTruth
      type_description_hash: 
        RIHS01_4bb43770671640714498912376da9b354e7517018aff76d5d31097d64c8c8736
  - message_count: 100
    topic_metadata:
      name: /tram_1/tacho/twist
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/TwistStamped
      type_description_hash: 
        RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64
  - message_count: 50
    topic_metadata:
      name: /its_g5/frames
      offered_qos_profiles: []
      serialization_format: cdr
      type: rcas_msgs/msg/RadioFrame
      type_description_hash: 
        RIHS01_a39e2758fb096df0f11a0d37e7ad9eb13944037004da237605233ecfc60f8c86
  version: 9
