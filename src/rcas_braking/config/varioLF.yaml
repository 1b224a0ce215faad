# Pragoimex VarioLF: Table I of the paper and the values identified in its
# field tests (M, K_t, notch). Length and width: the single-car VarioLF body
# (approximate published figures).
name: VarioLF
mass_kg: 21200.0            # curb weight, +-5 % (Table I); identified M
wheel_mass_kg: 195.0        # m_w
wheel_radius_m: 0.35        # r
traction_constant: 2352.0   # K_t, N m per notch (identified)
max_power_w: 360000.0       # 4 x 90 kW
brake_notch: -7             # maximal service braking
max_speed_mps: 18.0556      # 65 km/h
length_m: 15.1
width_m: 2.48
torque_rate_per_s: 3.0      # torque lag of eq. 4
resistance_n_per_kg: 0.0147 # F_r = 0.0147 M + 125.83 v
resistance_n_per_mps: 125.83
