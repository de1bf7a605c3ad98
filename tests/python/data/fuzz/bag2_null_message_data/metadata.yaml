rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 1
  files:
  - duration:
      nanoseconds: 1
    message_count: 2
    path: bag_0.db3
    starting_time:
      nanoseconds_since_epoch: 1000
  message_count: 2
  relative_file_paths:
  - bag_0.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 2
    topic_metadata:
      name: /l
      offered_qos_profiles: []
      serialization_format: cdr
      type: livox_ros_driver/msg/CustomMsg
      type_description_hash: 
        RIHS01_94041b4794f52c1d81def2989107fc898a62dacb7a39d5dbe80d4b55e538bf6d
  version: 9
