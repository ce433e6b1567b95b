# The simulated inspection demo (`cargo xtask demo`): the sim and the whole stack, each node its
# own process, as `ros2 launch` would start them. Nodes run in the repository root, so
# model paths are relative to it (params_files would be relative to this directory).
shutdown_timeout: 15
# rustdds logs every datagram over 1,500 bytes at WARN (each 64 KB image fragment run): at warn
# that is ~20,000 lines a minute of noise, so it is kept to errors.
env: {RUST_LOG: "info,rustdds=error"}
nodes:
  - package: sim_node
    name: sim
    parameters:
      seed: 7
      rate_factor: 1.0
      # 10 Hz leaves CPU for the detector on a 2-core machine; the D435 default is 30.
      camera_rate_hz: 10.0
      # image_transport copies: on a lossy network the nodes take them for lost raw frames.
      publish_compressed: true
      # Start looking at a cluster from 38 cm, so several berries are in view.
      start_facing_berry: 4
      start_distance: 0.38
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
      # v2: ensemble heads and the distance (models/accuracy/MODEL_CARD.md).
      model_path: models/accuracy/accuracy_v2.onnx
