# Vehicle limits, capture timing, budgets and link timeouts (client and simulator).
max_speed_h_m_s: 1.5
max_speed_v_m_s: 0.8
max_accel_m_s2: 1.0
max_yaw_rate_rad_s: 0.785     # 45 deg/s
hold_s: 1.0                   # hover after settling, before each capture
capture_timeout_s: 2.0        # wait this long for the camera's confirmation
capture_retries: 2            # extra attempts at the same pose
on_missing_capture: continue  # or abort
settle_position_m: 0.10
settle_speed_m_s: 0.05
settle_yaw_deg: 2.0
setpoint_rate_hz: 20.0        # 5-50 Hz; with feed-forward guided_timeout_s >= 4 periods
hold_setpoint_rate_hz: 10.0   # while the target is fixed; PX4 needs > 2 Hz (COM_OF_LOSS_T 1 s)
takeoff_height_m: 1.5         # the path's first row is this high above the take-off point
end_action: land              # or hover
battery_budget_s: 1200.0      # flight time the battery allows, reserve excluded
battery_min_percent: 25.0     # return to the start and land below this
max_altitude_m: 15.0          # above the take-off point
geofence_margin_m: 0.5        # beyond the flight volume
heartbeat_timeout_s: 1.5      # vehicle silent this long: link lost
link_loss_abort_s: 30.0       # lost this long: the vehicle has landed itself; give up
command_timeout_s: 0.5        # as MAVSDK: 0.5 s per try
command_retries: 10           # 11 tries: at 20 % loss each way a round trip fails 36 %, all 11
                              # 1.3e-5 a command, 0.05 % a flight of ~35 (6 tries: 0.2 %, 7 %)
connect_timeout_s: 30.0
arm_timeout_s: 60.0           # position estimate can take a while after boot
origin_m: null                # null: below the first row by takeoff_height_m
heading_deg: 0.0              # cloud +x is east, +y north (ENU)
home_lat_deg: 49.5938         # take-off point (Olomouc, as in the thesis)
home_lon_deg: 17.2509
home_alt_m: 219.0
# capture policy, tracking, second chances (docs/flying.md, "Capturing in a real hover")
capture_window_s: 16.0        # after hold_s, look this long for the best moment to shoot
capture_tolerance_m: 0.35     # allowed error where path.csv has no tolerance_m column
capture_latency_s: 0.15       # trigger to exposure: speed x this is added to the error
expected_hover_error_m: 0.2   # this vehicle's hover error (PX4 SIH ~0.2 m); warns on tight plans
capture_passes: 1             # revisits of missing captures before returning home
revisit_window_s: 24.0        # capture window on a revisit (the flight back cost ~200 s)
setpoint_feed_forward: acceleration  # none, velocity or acceleration (with position and yaw)
max_jerk_m_s3: 2.0            # jerk limit of the setpoint motion (null: none, the trapezoid)
max_accel_v_m_s2: 0.5         # vertical part of the acceleration (null: max_accel_m_s2 alone)
guided_timeout_s: 0.25        # ArduPilot GUID_TIMEOUT set with feed-forward (null: leave it)
max_cross_track_m: 0.45       # off the planned segment by more: hold (0.75 x demo clearance)
estimate_hysteresis_s: 1.0    # a position-estimate change counts after lasting this long
# gimbal pointing (docs/flying.md, "Pointing the gimbal")
gimbal_pitch_tolerance_deg: 2.0 # capture once the measured pitch is this close to the planned
gimbal_settle_timeout_s: 5.0  # wait this long for the gimbal at a capture, else a miss
