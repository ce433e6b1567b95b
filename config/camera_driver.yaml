# camera_driver (packages/camera_driver): an emulated RealSense D435 with realsense-ros 4.x's
# interface, replaying an image folder or a rosbag2 MCAP recording. ROS 2 YAML parameter file:
#   cargo run --release -p camera_driver -- --ros-args --params-file config/camera_driver.yaml \
#       -p source:=/path/to/folder_or_bag
/**/camera_driver:
  ros__parameters:
    # realsense-ros launch arguments: topics under /<camera_namespace>/<camera_name>/...,
    # frames <camera_name>_link, <camera_name>_color_optical_frame, ...
    camera_name: camera
    camera_namespace: camera
    # An image folder (color/ + depth/ + camera_info.yaml) or a rosbag2 directory / .mcap file.
    source: ""
    # camera_calibration_parsers YAML overriding the source's calibration ("" = the source's).
    intrinsics: ""
    enable_color: true
    enable_depth: true
    rgb_camera:
      color_profile: 640x480x30
    depth_module:
      depth_profile: 640x480x30
    align_depth:
      enable: true
    pointcloud:
      enable: false
    publish_tf: true
    # Source seconds per wall second (0 = as fast as possible); changeable at run time.
    rate_factor: 1.0
    loop: true
    # image_transport /compressed (JPEG) and /compressedDepth (PNG).
    publish_compressed: true
    jpeg_quality: 95
    png_level: 2
    # Memory for prepared frames reused on later laps, MB.
    cache_mb: 512
    bag:
      color_topic: /camera/camera/color/image_raw
      depth_topic: /camera/camera/aligned_depth_to_color/image_raw
      camera_info_topic: /camera/camera/color/camera_info
      sync_tolerance: 0.015
