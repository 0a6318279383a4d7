# The demo church's flat ceiling (14 m up, scenes/church.py), photographed looking up.
camera: camera_upward.yaml
planner: planner.yaml
vehicle: vehicle.yaml
cloud:
  path: ../out/scene/church.ply    # generated on first use (demo_scene_seed)
  up_axis: "+z"
  demo_scene_seed: 7
box:                               # the ceiling z = 14 over the middle of the nave
  min_m: [4.0, 2.0, 13.8]
  max_m: [20.0, 10.0, 14.2]
  yaw_deg: 0.0
