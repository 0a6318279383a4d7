# The exterior demo: a gabled facade on the ground with a cable, a tree, a railing and a
# lamp post in front (scenes/facade.py), photographed with a pitching camera.
camera: camera_gimbal.yaml
planner: planner_facade.yaml
vehicle: vehicle.yaml
cloud:
  path: ../out/facade/facade.ply   # generated on first use (demo_scene_seed)
  up_axis: "+z"
  demo_scene_seed: 0
  demo_scene: facade
box:                               # the facade face y = 0, above a 5 cm lip at the ground
  min_m: [-0.2, -0.12, 0.05]
  max_m: [12.2, 0.12, 12.2]
  yaw_deg: 0.0
