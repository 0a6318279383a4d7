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
georef:                            # where the demo church stands (docs/frames.md)
  origin_lat_deg: 49.59371459      # the cloud's (0, 0, 0), so that the take-off point
  origin_lon_deg: 17.25073403      # (12, 9.5, 0) is vehicle.yaml's home (Olomouc)
  origin_alt_m: 219.0              # AMSL (altitude_datum: amsl)
  x_bearing_deg: 90.0              # +x points east: the cloud is ENU
