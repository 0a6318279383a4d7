# The facade (scenes/facade.py): 5 m working distance, 1 m clearance, a pitching camera.
overlap_x: 0.30
overlap_y: 0.30
max_view_angle_deg: 30.0      # P2: the gimbal's views of the lowest strip and past the tree
max_gsd_m: 0.0012
clearance_m: 1.0
desired_distance_m: 5.0
min_distance_m: 3.5
max_distance_m: 6.5
voxel_size_m: 0.20
start_m: [6.0, 8.0, 1.5]
ransac_distance_m: 0.03
min_plane_inliers: 500
flight_volume_min_m: [-5.0, 0.5, 0.3]   # in front of the facade, above the ground
flight_volume_max_m: [17.0, 11.0, 15.0]
