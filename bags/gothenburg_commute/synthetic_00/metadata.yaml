rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    generator.departure: free
    generator.driver_factor: '0.9683'
    generator.seed: '2026'
    generator.trip: '0'
    generator.version: '3'
    phev.start_time_known: 'false'
    phev.trip_name: synthetic_00
    source: 'SYNTHETIC: phev_core synth_trips 3, route gothenburg_commute (gothenburg_commute.yaml)'
    synthetic: 'true'
  duration:
    nanoseconds: 2624000000000
  files:
  - duration:
      nanoseconds: 2624000000000
    message_count: 5250
    path: synthetic_00_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 5250
  relative_file_paths:
  - synthetic_00_0.mcap
  ros_distro: jazzy
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 2625
    topic_metadata:
      name: /vehicle/twist
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/TwistStamped
      type_description_hash: RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64
  - message_count: 2625
    topic_metadata:
      name: /gps/fix
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/NavSatFix
      type_description_hash: RIHS01_62223ab3fe210a15976021da7afddc9e200dc9ec75231c1b6a557fc598a65404
  version: 9
