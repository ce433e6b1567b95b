# The simulated robot, started with `cargo run -p launch -- config/sim.launch.yaml`
# (or target/debug/launch config/sim.launch.yaml). Paths are relative to this directory.
# Perception and servoing nodes join this list as they land.
shutdown_timeout: 10
nodes:
  - package: sim_node
    name: sim
    parameters:
      seed: 7
      rate_factor: 1.0
      camera_rate_hz: 30.0
