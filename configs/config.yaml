# rich_ocp configuration: every key with its default (SI units unless the key says _deg/_mm).
# The JSON schema configs/schema.json is generated from rich_ocp/config/ (the single
# source of truth for types, ranges and defaults); a test checks this file equals the defaults.
# Override: `snakemake --configfile configs/quick.yaml`, `snakemake --config friction='{mu: 0.8}'`,
# or per stage `rich-ocp <stage> --set friction.mu=0.8`.

seed: 0                        # int >= 0: random seed of every stage

hand:
  description: configs/hand/rich_hand.yaml   # hand description YAML, relative to the repo root or absolute
  writing_fingers: [thumb, index, middle]    # exactly 3 distinct of thumb, index, middle, ring (registration order)
  internal_finger: null                      # thumb | index | middle | ring: its knuckle carries the palm contact; null: the hand YAML's internal_link.finger (index)
  internal_normal_hint: [0.0, 1.0, 0.0]      # 3-vector, non-zero: approximate outward normal of the internal link

pen:
  length: 0.18          # m, (0.02, 0.5]
  radius: 0.005         # m, (0.001, 0.03]
  mass: 0.02            # kg, (0, 1]
  tip_offset: 0.045     # m, (0, 0.3]: tip distance beyond the workspace centre along the pen axis

paper:
  normal: null          # 3-vector towards the pen (world frame), or null: derived from the registered pen
  tilt_deg: 45.0        # deg, [0, 80]: pen axis vs paper normal when normal is null (paper on the palm-contact side)
  c0: 0.05              # N, [0, 10]: Coulomb friction of the paper on the tip
  cv: 0.5               # N s/m, [0, 100]: viscous friction
  normal_force: 0.5     # N, [0, 50]: desired normal force on the paper
  eps_v: 0.01           # m/s, (0, 1]: regularisation of v/|v| (small values make the simulated tip chatter at rest)
  gravity: 9.81         # m/s^2, [0, 20]: gravity points along -normal

friction:
  mu: 1.0               # (0, 5]: fingertip friction coefficient
  c_max: 10.0           # N, (0, 1000]: maximum normal force per fingertip
  model: pyramid        # pyramid (linearised, the paper's) | cone (exact)

workspace:
  step_deg: 10.0        # deg, (0.5, 90]: joint-angle sampling step
  cell_mm: 5.0          # mm, (0.5, 50]: voxel edge of the common workspace

grasp:
  n_theta: 8            # int, [1, 64]: contact angles per finger about the pen axis, centred on the nominal angle
  n_axial: 5            # int, [1, 64]: axial contact positions per finger, centred on the nominal one
  span_deg: 105.0       # deg, [0, 360): total angular span of each finger's angles (first to last)
  span_axial_mm: 20.0   # mm, [0, 200]: total axial span of each finger's positions (first to last)
  W_w:                  # 6x6 symmetric PSD wrench weight of R_j (eq. 10), list of rows
    - [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    - [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
  W_f:                  # 3x3 symmetric positive definite per-finger force weight, list of rows
    - [1.0, 0.0, 0.0]
    - [0.0, 1.0, 0.0]
    - [0.0, 0.0, 1.0]
  rich: true            # select the optimum by Q_g with RICH (false: without); both are always computed
  filter: true          # collision filter; false evaluates all (n_theta*n_axial)^3 samples
  processes: 2          # int, [1, 64]: worker processes for the QPs
  collision_margin_mm: 1.0   # mm, [0, 20]: minimum link-pen and finger-finger clearance
  ik_starts: 16         # int, [1, 256]: IK starts per candidate (nominal posture first, then seeded random)
  min_hold_margin_N: 2.0  # N, [0, 100]: holdability filter: the LP margin d holding the pen still on the paper
  solver: auto          # auto | fast | cvxpy | daqp (auto: fast for pyramid, cvxpy for cone)

wrench:                 # desired wrench (eqs. 2, 15-17) and object-level feedback (rich_ocp/model/wrench.py)
  model: exact          # exact (derivatives of the pose map) | paper15 (eq. 15 lever approximation of a_obj)
  gravity: true         # include the pen's weight in w_obj
  pivot: point          # point (axis through axis_point_r, docs/conventions.md) | sphere (tangent to the internal-link sphere)
  pos_hz: 15.0          # Hz, [0, 200]: natural frequency of the tip-position feedback (0: off)
  pos_zeta: 1.0         # [0, 10]: its damping ratio
  rot_hz: 15.0          # Hz, [0, 200]: natural frequency of the pen-orientation feedback (0: off)
  rot_zeta: 1.0         # [0, 10]: its damping ratio

sim:                    # writing simulation in MuJoCo (rich_ocp/sim/)
  control_hz: 1000.0    # Hz, [50, 20000]: control rate of the per-step LP
  physics_dt: 0.0005    # s, (0, 0.01]: MuJoCo step; must divide 1/control_hz
  modes: [object]       # object | hand: modes of the default targets (rule all)
  variants: [rich, norich]   # controller variants of the default targets
  lp: simplex            # simplex (compiled, default) | direct (DAQP) | cvxpy (reference)
  force_objective: margin  # margin (the paper's LP) | margin_then_min_force (then least total normal force)
  min_force_eps: 0.05   # [0, 1): margin_then_min_force keeps d >= d* - eps |d*|
  lp_tie_break: least_norm    # least_norm | none: a unique force where the LP optimum is a face (docs/conventions.md)
  lp_tie_break_delta_N: 1.0e-6    # N, [1e-9, 1e-3]: how far below the optimum the tie-break may go
  paper_x_hint: [0.0, 0.0, 1.0]   # 3-vector: paper x axis hint (projected onto the paper); paper y = normal x paper x
  paper_friction: model # model (frictionless contact + eq. 17 at the tip) | mujoco (MuJoCo Coulomb friction)
  palm_friction: false  # object mode: friction at the internal-link contact (false: pure normal reaction)
  contact_timeconst: 0.002   # s, (0, 0.1]: solref time constant of the pen's contacts (>= 2 physics_dt)
  settle_s: 0.1         # s, [0, 5]: hold the first tip position before the plan starts
  drop_tip_mm: 5.0      # mm: tip error that counts as a dropped pen
  drop_axis_mm: 3.0     # mm: pen axis this far from the pivot counts as dropped
  palm_gap_mm: 0.5      # mm: pen surface this far from the internal link = no palm contact
  palm_loss_s: 0.2      # s: palm contact lost this long counts as a drop
  object_hand: false    # object mode: keep the non-colliding hand in the model (for renders); false is faster
  object_torques: ik    # ik (J^T f at an IK posture following the pen) | zero
  hand:                 # hand mode (rich_ocp/sim/hand_mode.py): the hand holds the pen through real contacts
    impratio: 100.0     # [1, 1000]: friction/normal impedance ratio; MuJoCo's soft-friction creep ~ 1/impratio
    cone: elliptic      # elliptic | pyramidal
    contact_timeconst: 0.002   # s, (0, 0.1]: solref time constant of fingertip/palm/paper contacts (>= 2 physics_dt)
    contact_dampratio: 1.0     # (0, 10]: solref damping ratio
    noslip_iterations: 0       # int, [0, 100]: MuJoCo noslip iterations (0: off)
    initial_gap_mm: 0.001          # mm, [-0.5, 0.5]: fingertips start this far outside the pen (no contact decided by rounding)
    armature: 0.001     # kg m^2, [0, 1]: finger-joint armature (reflected motor inertia)
    damping: 0.01       # N m s/rad, [0, 10]: finger-joint damping
    kp: 2.0             # N m/rad: joint PD stiffness towards the IK posture that follows the pen
    kd: 0.05            # N m s/rad: joint PD damping
    null_gain: 0.01     # [0, 1]: per-step pull of the IK posture towards the grasp posture (null space)
    ring_q: [0.0, 1.3, 1.3, 1.2]   # rad: curled ring finger
    settle_s: 0.3       # s, [0, 5]: hold the first tip position before the plan starts
    grip_ramp_s: 0.2    # s, [0, 5]: ramp of the finger forces from 0
    drop_mm: 10.0       # mm: tip error that counts as a dropped pen
    lost_contact_s: 0.05       # s: < 2 fingertips on the pen this long = dropped
    slip_mm: 5.0        # mm: net sliding of a fingertip on the pen that counts as slip
    link_contact_N: 0.05       # N: force on a non-fingertip hand geom counted as a link contact
    ref_filter_hz: 30.0 # Hz: low-pass of the IK posture's derivatives
    record_hz: 50.0     # Hz, [0, 1000]: qpos snapshots for rendering (0: none)
    follow_grasp_hz: 2.0       # Hz: low-pass of the fingertip centres the posture holds (0: fixed grasp)
    palm_free: true     # joint PD leaves the palm-gap direction to the LP while RICH is active
    paper_height_tol_mm: 0.15  # mm: |tip height| counted as on the paper (summary)
    palm_contact_N: 0.001      # N: palm force counted as palm contact (summary)

writing:                # timing and limits of all paths (rich_ocp/paths/ WritingConfig)
  max_speed_mm_s: 20.0  # mm/s: maximum tip speed while writing
  max_acc_mm_s2: 200.0  # mm/s^2: maximum tangential and normal tip acceleration
  lift_mm: 3.0          # mm: pen lift between strokes
  corner_deg: 30.0      # deg: sharper direction changes are stop points
  travel_speed_mm_s: 20.0    # mm/s: maximum tip speed of pen-up moves
  dwell_s: 0.2          # s: rest, pen down, at the start and at the end
  area_mm: [15.0, 15.0] # mm: half-width and half-height of the writing area around the paper origin
  smooth_s: 0.025       # s: half-width of the time kernel that smooths the speed profile
  max_duration_s: 600.0 # s, (0, 86400]: longest plan accepted; a longer path is refused before it is sampled

ocp:                    # CasADi trajectory optimisation (rich_ocp/ocp/)
  transcription: collocation   # collocation (minimal coordinates, inverse dynamics) | multiple_shooting (RK4, small N)
  collocation: legendre # legendre | radau: node family per interval
  degree: 3             # int, [1, 9]: nodes per interval (collocation degree)
  n_intervals: null     # int, [2, 4000]: knot intervals over the path; null: knots_per_s x its duration
  knots_per_s: 52.0     # 1/s: knot intervals per second of the path (the default triangle: 200 over 3.85 s)
  rk4_steps: 4          # int, [1, 50]: multiple shooting: RK4 substeps per interval
  solver: ipopt         # ipopt (the reference, default) | fatrop (structure-exploiting Riccati)
  w_tau: 1.0            # 1/(N m)^2 s: weight of the integrated squared joint torques
  w_force: 0.01         # 1/N^2 s: weight of the integrated squared fingertip forces
  w_dq: 0.0001          # s/rad^2: regularisation of joint velocities
  w_ddq: 1.0e-05        # s^3/rad^2: regularisation of joint accelerations
  w_centre: 1000.0      # 1/(m^2 s): fingertip-sphere centres near their pen-fixed places
  w_posture: 0.01       # 1/(rad^2 s): joints near the contact-tracking posture (the grasp's posture family)
  hessian: exact        # exact | limited-memory (IPOPT only)
  max_iter: 1000        # int: solver iteration limit
  tol: 1.0e-08          # solver tolerance
  constr_viol_tol: 1.0e-09   # IPOPT constr_viol_tol
  mu_scale: 0.5         # (0, 1]: OCP cones use mu_scale * friction.mu (margin against slip)
  c_r_min: 0.0          # N, [0, 100]: minimum normal force per fingertip
  min_friction_margin_N: 0.0   # N, [0, 10]: the plan's friction margin, at the nodes and margin_points per interval (0: no rows)
  min_normal_force_N: 0.0      # N, [0, 100]: floor of each fingertip's normal force at the same points (0: no rows)
  margin_points: 8      # int, [2, 100]: evenly spaced points per interval (ends included) for the margin rows
  fn_max: 5.0           # N: upper bound of the paper normal force (lower bound paper.normal_force)
  refine: 10            # int: verification: fine re-integration steps per node interval
  guess: lp_run         # lp_run (forces, xi_pred of sim/<path>/object_rich.csv at the nodes; falls back to ik_lp) | ik_lp
  replay: true          # replay the optimum in the MuJoCo hand mode
  replay_law: object_fb # object_fb (joint PD + the LP controller's object-level PD wrench through the contact Jacobians) | pd (joint PD only)
  replay_squeeze_N: 0.5 # N, [0, 10]: object_fb: floor of the internal squeeze in the null space of G_f (0.25 lost a fingertip on the logo)
  replay_grip_margin_N: 1.0   # N, [0, 10]: the squeeze rises until the commanded forces keep this friction margin (0: off)
  replay_slip_margin_N: 0.25  # N, [0, 10]: slip reflex on the measured forces' friction margin (0: off)
  replay_grip_decay_s: 0.1    # s: the slip reflex's decay
  replay_kp: 0.5        # N m/rad: replay joint PD stiffness towards the optimal trajectory
  replay_kd: 0.02       # N m s/rad: replay joint PD damping
  replay_settle_s: 0.1  # s, [0, 5]: replay holds the first knot this long before the plan
  print_level: 0        # int, [0, 12]: solver print level (progress is logged at INFO either way)
  mpc:                  # receding-horizon re-planning in MuJoCo hand mode (rich_ocp/ocp/mpc.py, rich-ocp mpc)
    horizon_s: 0.1      # s: window length
    knots: 5            # int: knot intervals per window
    degree: 2           # int or null: collocation nodes per knot interval of a window (null: ocp.degree; 2: ~0.75x the solve time of 3)
    rate_hz: 50.0       # 1/s: re-planning rate (its period: a whole number of knot intervals)
    solver: ipopt       # ipopt | fatrop (primal warm start only)
    warm_start: true    # previous solution shifted by the period (IPOPT: also the multipliers)
    max_iter: 10        # int: iteration cap per solve (first window: ocp.max_iter)
    tol: 1.0e-06        # solver tolerance per solve
    mu_strategy: monotone   # monotone (from mu_init; an unusable solve is re-solved with the adaptive update) | adaptive
    mu_init: 1.0e-08    # IPOPT's barrier parameter in a warm solve's first iteration (the fallback's and FATROP's: 1e-4)
    accept_violation: 1.0e-06   # a capped solve is used when its largest row violation is at most this
    optimize: O1        # O0 | O1 | O2: the window's compiled NLP (O1: Hessian ~2.4x faster, ~60 s compile once, cached)
    deadline: count     # count (late solves logged, plan used: deterministic) | enforce (late = discarded)

render:                 # offscreen MuJoCo renders: videos and Fig. 6 (rich_ocp/sim/render.py)
  fps: 20.0             # 1/s, [1, 120]: video frame rate
  width: 640            # px: video width
  height: 480           # px: video height
  shadows: false        # videos: shadows (about 3x the frame time in software rendering)
  reflections: false    # videos: reflections
  geom_slices: 12       # [4, 64]: tessellation of round geoms (MuJoCo's default 28 costs about 2x)
  figure_shadows: true  # Fig. 6's stills: shadows and reflections

disturbance:            # external force pulses on the writing pen (rich_ocp/study/disturbance.py, Fig. 2's claim)
  path: triangle        # the paths: entry written while the pulses are applied
  modes: [object, hand]
  directions: [into_palm, off_palm, lateral_pos, lateral_neg, into_paper, off_paper]   # object frame at the registered pose
  t_pulse_s: 0.5        # s: plan time of the pulse
  duration_s: 0.02      # s
  point: tip            # tip | com: where the pulse acts
  window_s: 0.5         # s simulated after the pulse
  max_N: 10.0           # N: the search's upper end
  resolution_N: 0.05    # N: bisection resolution
  recovery_mm: 0.3      # mm: tip error counted as recovered

robustness:             # every controller under model error and pushes (rich_ocp/study/robustness.py, fig_robustness)
  controllers: [lp_rich, ocp_replay, mpc]   # the hand-mode RICH LP, the OCP's plan replayed, the MPC
  cases: [nominal, pen_mass_x0.5, pen_mass_x1.5, mu_x0.7, pen_radius_+0.5mm, contact_offset_1mm, torque_noise_2pct]
  pulses: from_lp       # from_lp (the others tried at the LP's largest pulse first) | full | none
  directions: [into_palm, off_palm, lateral_pos, lateral_neg, into_paper, off_paper]   # the disturbance block's pulse

hypothesis:             # the hypothesis as the paper states it (Sec. I, Fig. 2; rich_ocp/study/hypothesis.py)
  minimal:              # the minimal model (rich_ocp/study/minimal_fig2.py): one active force + a wall vs two active forces
    force_N: 1.0        # N: |f_f|
    mass: 0.02          # kg: the body (the pen's mass)
    radius: 0.005       # m: the spherical body, point contact with the wall
    mu: 0.5             # friction at the contact (< 1 so that mu |f_f| differs from |f_f|)
    cone: elliptic      # elliptic | pyramidal (minimal_cones.csv measures both)
    impratio: 100.0     # [1, 1000]: friction creep ~ 1/impratio
    timestep: 0.0005    # s
    contact_timeconst: 0.002   # s, >= 2 timestep
    settle_s: 0.1       # s: the active force(s) alone first
    ramp_to: 3.0        # |f_e| / |f_f| at the end of the slow ramp
    ramp_s: 3.0         # s: duration of the ramp
    pulse_s: 0.02       # s: each pulse
    pulse_to: 3.0       # largest pulse |f_e| / |f_f|
    pulse_points: 31    # pulse magnitudes from 0 to pulse_to
    window_s: 0.2       # s from the pulse's start
    hold_mm: 0.1        # mm: displacement counted as held
    record_hz: 100.0    # Hz: ramp rows written
  path: triangle        # the paths: entry whose first point the pen is held at
  modes: [object, hand]
  variants: [frozen_palm, frozen_nopalm, closed_rich, closed_norich, closed_nopalm]
  directions: [into_palm, off_palm, lateral_pos, lateral_neg, into_paper, off_paper]
  t_s: 0.0              # s: plan time of the freeze and the disturbance; the pen is held at rest from then
  duration_s: 0.02      # s: a pulse
  point: tip            # tip | com: where the pulses act
  window_s: 0.3         # s simulated from the disturbance's start
  max_N: 10.0           # N: the bisection's upper end
  resolution_N: 0.2     # N: bisection resolution
  recovery_mm: 0.3      # mm: tip error counted as recovered (trials.csv)
  sweep_window_s: 0.1   # s: the sweep's displacement is read then, against the undisturbed run
  hold_mm: 0.05         # mm: sweep displacement counted as held
  sweep_to: 1.5         # the sweep's last magnitude / |f_f| (the frozen palm grip's resultant fingertip force)
  sweep_points: 13      # magnitudes from 0 to sweep_to
  sweep_point: palm     # palm (p_r, the palm reaction's line) | tip | com
  sweep_directions: [into_palm, off_palm]
  sweep_variants: [frozen_palm, frozen_nopalm]

claims:                 # the paper's claims one by one (rich_ocp/study/claims.py): the force saving's sensitivity
  path: triangle        # the paths: entry of the sensitivity runs
  modes: [object]       # object | hand: modes of the sensitivity runs
  sensitivity:          # one change at a time, each with and without RICH (keys of friction, paper, wrench, writing, sim; pen.mass); [] drops a key
    friction.c_max: [2.0, 5.0, 10.0]
    paper.normal_force: [0.5, 2.0]
    pen.mass: [0.02, 0.1]
    writing.max_speed_mm_s: [20.0, 60.0]
  min_force_eps: [0.05, 0.5]   # every setting also with sim.force_objective margin_then_min_force at these eps
  much_smaller_pct: 25.0       # %: a saving at least this large counts as "much smaller"
  max_plan_s: null      # s: cut the sensitivity runs' plan here (null: the whole path)

grasp_task:             # the grasp chosen for the writing task (rich_ocp/study/grasp_task.py, docs/sweep.md): one job per grasp
  k_top: 3              # int, [1, 1000]: holdable grasps with the largest Q_g (the first is the grasp stage's optimum)
  k_random: 3           # int, [0, 1000]: random holdable grasps among the others (seeded by seed)
  paths: [triangle, logo]   # entries of paths: that every grasp writes
  ocp:                  # overrides of the ocp block for the study's OCP (a coarser OCP, for speed)
    n_intervals: 16
    replay: false
  compile: false        # compile the study's OCP to C (one library per grasp and path); interpreted is faster here
  dense_dt_s: 0.002     # s, (0, 0.1]: sampling period of the OCP's dense trajectory for the metrics
  min_margin_N: 0.5     # N, [0, 100]: the task optimum: least OCP effort among grasps with at least this friction margin
  margin_from: hand_lp  # hand_lp (the hand-mode RICH-LP run's smallest margin) | ocp (the OCP plan's)

paths:                  # writing paths; add your own (kinds: triangle, logo, text, svg)
  - name: triangle
    kind: triangle
    side_mm: 20.0
  - name: logo          # the letters "RI" in a Hershey font (height_mm 15, font futural by default)
    kind: logo

sweep:                  # parameter sweep: `snakemake sweep` (docs/sweep.md); not part of the default run
  grid: {}              # dotted key -> list of values, e.g. {friction.mu: [0.5, 1.0], pen.radius: [0.004, 0.005]}; {}: no sweep
  simulate: false       # also one writing simulation of `path` in `mode` per point and variant (rich, norich)
  path: triangle        # the entry of paths: the sweep's simulations write
  mode: object          # object | hand
  max_points: 1000      # int, [1, 100000]: largest grid accepted
