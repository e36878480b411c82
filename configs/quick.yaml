# Quick sizes: the whole workflow in minutes (tests and CI use these).
# Merged over configs/config.yaml: `snakemake --configfile configs/quick.yaml`,
# `rich-ocp <stage> --config configs/config.yaml --config configs/quick.yaml`.

workspace:
  step_deg: 15.0        # deg: coarser joint sampling (6,517 samples; 17 common cells)
  cell_mm: 10.0         # mm: coarser cells

grasp:
  n_theta: 5            # 5 angles x 4 axial = 20 candidates per finger, 8,000 samples (69 kept, 3 holdable).
  n_axial: 4            # Its optimum is held in hand mode with and without RICH on both quick paths, as the
                        # default's is; 6 x 4's optimum dropped the quick triangle without RICH while settling

# writing simulation: a small, fast triangle (the logo keeps its size: its letters need it)
paths:
  - name: triangle
    kind: triangle
    side_mm: 8.0
  - name: logo
    kind: logo
writing:
  max_speed_mm_s: 30.0
  max_acc_mm_s2: 400.0
  travel_speed_mm_s: 30.0
  dwell_s: 0.05
ocp:
  n_intervals: 10       # small OCP for tests
  rk4_steps: 3          # multiple shooting: fewer substeps (its symbolic Hessian grows with them)
  mpc:
    optimize: O0        # the tests' windows: compiled in seconds (O1 is for real-time solves)
disturbance:            # a coarser search (the default triangle's table needs the defaults)
  resolution_N: 0.2
  window_s: 0.3
robustness:             # two model-error cases, one pulse direction (the quick workflow runs it three times in tests)
  cases: [nominal, pen_mass_x1.5]
  directions: [off_palm]
hypothesis:             # fewer pulse magnitudes and sweep points, a coarser search
  minimal:
    pulse_points: 16
    ramp_s: 2.0
  resolution_N: 0.4
  window_s: 0.2
  sweep_points: 7
claims:                 # shorter sensitivity runs, one eps of the second LP
  min_force_eps: [0.5]
  max_plan_s: 1.5
grasp_task:             # 2 + 2 grasps (the quick grasp stage holds only a few), a smaller study OCP
  k_top: 2
  k_random: 2
  ocp:
    n_intervals: 10
