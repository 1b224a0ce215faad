# Parameters of one tram's RCAS graph (the follower of the field tests).
# Keys match the nodes in any namespace (/**/name), so one file serves every tram
# started with its own namespace and station id.
/**:
  ros__parameters:
    station_id: 1001
    map_file: ''                # one track map for the whole tram (every node reads it; empty:
                                # the bundled depot track). Braking and collision judge no state
                                # made on another map (TramState.map_digest).

/**/estimator:
  ros__parameters:
    track_id: depot_1           # the field tests start on this track, facing +s
    branch_rule: multi_hypothesis   # or paper, or single_track (the paper's one-track filter)
    rate_hz: 10.0
    publish_on_fix: true        # event-driven: a state per fix; false: at the 10 Hz timer only
    q: 1.0                      # Table I
    var_s: 25.0                 # sigma_1
    var_v: 0.25                 # sigma_2
    var_a: 0.1                  # sigma_3
    standstill_speed_std_mps: 0.05  # two tachograph zeros in a row: standing (wheel pulses)
    driving_direction: 1
    antenna_offset_m: 2.0       # OBU antenna on the roof above the cab
    max_offtrack_m: 25.0
    max_position_std_m: 10.0
    max_speed_std_mps: 3.0
    gnss_timeout_s: 2.0

/**/braking:
  ros__parameters:
    tram_type_file: ''          # empty: the bundled VarioLF (Table I)
    adhesion_c: 1.0             # dry nominal; wet: 0.2
    adhesion_d: 1.0
    grade: 0.0

/**/v2x_bridge:
  ros__parameters:
    vehicle_length_m: 15.1
    vehicle_width_m: 2.48
    denm_transmission_interval_s: 0.5

/**/collision:
  ros__parameters:
    reaction_time_s: 1.0        # t_r (Table I)
    safety_margin_m: 1.0        # d_s deployed (Table I: 0 m, to judge the predictor, not a driver)
    uncertainty_sigmas: 2.0     # d_s widened by 2 sigma of the gap (estimate + CAM confidences); 0: the paper
    caution_time_s: 2.0
    max_lateral_m: 1.5
    cam_timeout_s: 5.0          # 1 Hz CAMs with 2-3 s gaps are normal; stale ones are widened
    on_sight_speed_mps: 3.0     # trams close up in a queue on sight: no warning of a tram ahead closed
    on_sight_max_speed_mps: 4.2 # in on slower than this, while I drive below 15 km/h
    normal_braking_mps2: 1.3    # no WARNING tone while a planned stop at this rate still stops short (a tram ahead, a merge)
    braking_uncertainty_sigmas: 1.0   # while I brake aimed at a tram ahead (held, ending within 2 sigma past it): 1 sigma of the gap, not 2
    lookahead_s: 0.1            # one decision period (0: the paper's eq. 3 exactly)
    stale_after_s: 1.5          # older CAMs are widened by what the tram can have done since
    warning_hold_s: 2.0
    release_margin_m: 3.0

/**/driver_alert:
  ros__parameters:
    output_dir: out/alerts      # tones are written here when there is no sound card
