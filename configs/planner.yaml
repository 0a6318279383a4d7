# What the images must achieve (the thesis's P1-P8) and how the planner searches.
overlap_x: 0.30               # P6, along the wall
overlap_y: 0.30               # P6, up the wall
max_view_angle_deg: 20.0      # P2: angle between view ray and plane normal
max_gsd_m: 0.0012             # P3: at most 1.2 mm per pixel at the worst point of a cell
clearance_m: 0.60             # P1: epsilon, distance from every obstacle point
desired_distance_m: 5.5       # working distance (the footprint is cut for it)
min_distance_m: 4.0           # candidate poses are searched between these
max_distance_m: 6.5
voxel_size_m: 0.20            # occupancy grid for clearance, occlusion and paths
start_m: [12.0, 9.5, 1.5]     # start/home hover point (cloud frame, m)
ransac_distance_m: 0.04       # RANSAC inlier threshold
min_plane_inliers: 500
flight_volume_min_m: null     # null: the cloud's bounding box less the clearance
flight_volume_max_m: null
hover_margin_m: null          # margin (P7, clearance) per capture; null: expected_hover_error_m
