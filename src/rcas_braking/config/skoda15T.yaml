# Skoda 15T ForCity (Prague, three sections, 100 % low floor).
# Published: mass 43 790 kg (DPP workshop data sheet; Wikipedia gives 42 t),
# length 31.4 m, width 2.46 m, 16 x 46.6 kW = 745.6 kW, design speed 80 km/h
# (limited to 60 km/h in Prague).
# Not published in the sources we have: the wheel radius (0.31 m, i.e. a 620 mm
# wheel, is typical of independent-wheel low-floor bogies) and the wheel mass;
# replace them with the operator's figures.
# Calibrated: K_t so that the service-braking notch -7 gives 2.0 m/s^2 of motor
# braking on the empty tram: K_t = 2.0 * (M + m_w/2) * r / 7.
name: Skoda15T
mass_kg: 43790.0
wheel_mass_kg: 400.0
wheel_radius_m: 0.31
traction_constant: 3896.0
max_power_w: 745600.0
brake_notch: -7
max_speed_mps: 22.2222      # 80 km/h
length_m: 31.4
width_m: 2.46
torque_rate_per_s: 3.0
resistance_n_per_kg: 0.0147
resistance_n_per_mps: 125.83
