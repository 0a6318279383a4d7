# The demo camera on a pitching gimbal (as on most multirotors used for this work).
image_width_px: 4000
image_height_px: 3000
sensor_width_m: 0.0132        # 1-inch-type sensor, 13.2 mm wide
hfov_deg: 30.0
focal_length_m: null
focus_distance_m: 5.0         # fixed focus at the facade's working distance
f_number: 8.0
circle_of_confusion_m: 0.000011
gimbal_pitch_min_deg: -90.0   # straight down
gimbal_pitch_max_deg: 30.0    # up to 30 deg above the horizon
