# Camera intrinsics and optics. Copy and edit for your camera.
# SI units: meters; angles only in keys ending in _deg.
# Give exactly one of hfov_deg and focal_length_m (the other follows from sensor_width_m).
image_width_px: 4000
image_height_px: 3000
sensor_width_m: 0.0132        # 1-inch-type sensor, 13.2 mm wide
hfov_deg: 30.0                # as in the thesis (FOV_x = pi/6)
focal_length_m: null
focus_distance_m: 5.5         # fixed focus at the working distance
f_number: 8.0
circle_of_confusion_m: 0.000011   # ~ sensor diagonal / 1500
gimbal_pitch_min_deg: 0.0     # camera pitch range (positive up); 0 and 0: a fixed, level camera
gimbal_pitch_max_deg: 0.0
