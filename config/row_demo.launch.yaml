# The row inspection demo (`cargo xtask demo`): the sim with a 0.9 m row, the perception and
# servo stack, the base driver (NavigateToPose on /odom and /cmd_vel) and the row inspector,
# each node its own process, as `ros2 launch` would start them. Nodes run in the repository
# root, so paths are relative to it.
shutdown_timeout: 15
# k logs every link of the chain it builds at info.
env: {RUST_LOG: "info,rustdds=error,k=warn"}
nodes:
  - package: sim_node
    name: sim
    parameters:
      seed: 7
      # 3 plants, 0.9 m of row (xtask's inspect_row goal runs from x = -0.45 to 0.45): a few stops
      # of the base, a demo of a few minutes; row_eval inspects rows of any length.
      plants_per_row: 3
      rate_factor: 1.0
      camera_rate_hz: 10.0
      publish_compressed: true
  - package: detector
    name: detector
    parameters:
      model: models/detector/strawberry_rgbd.onnx
      confidence: 0.5
  - package: widest_region
    name: widest_region
    parameters:
      method: regressor
      model: models/widest_region/widest_region.onnx
  - package: servo
    name: servo
    parameters:
      model_path: models/accuracy/accuracy_v2.onnx
  - package: base_driver
    name: base_driver
  - package: row_inspector
    name: row_inspector
    parameters:
      report_dir: target/demo/row_report
