# The built-in demo: the generated church interior and its pair of stained-glass windows.
# camera/planner/vehicle are paths relative to this file.
camera: camera.yaml
planner: planner.yaml
vehicle: vehicle.yaml
cloud:
  path: ../out/scene/church.ply    # generated on first use (demo_scene_seed)
  up_axis: "+z"
  demo_scene_seed: 7
box:                               # the two windows' glass (scenes/church.py)
  min_m: [7.8, -0.45, 2.3]
  max_m: [16.2, -0.15, 11.7]
  yaw_deg: 0.0
