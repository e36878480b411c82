# rich_ocp configuration: every key with its default (SI units unless the key says _deg/_mm).
# The JSON schema configs/schema.json is generated from rich_ocp/config.py (the single
# source of truth for types, ranges and defaults); a test checks this file equals the defaults.
# Override: `snakemake --configfile configs/quick.yaml`, `snakemake --config friction='{mu: 0.8}'`,
# or per stage `rich-ocp <stage> --set friction.mu=0.8`.

seed: 0                        # int >= 0: random seed of every stage

hand:
  description: configs/hand/rich_hand.yaml   # hand description YAML, relative to the repo root or absolute
  writing_fingers: [thumb, index, middle]    # exactly 3 distinct of thumb, index, middle, ring (registration order)
  internal_finger: index                     # thumb | index | middle | ring: its knuckle carries the palm contact
  internal_normal_hint: [0.0, 1.0, 0.0]      # 3-vector, non-zero: approximate outward normal of the internal link

pen:
  length: 0.18          # m, (0.02, 0.5]
  radius: 0.005         # m, (0.001, 0.03]
  mass: 0.02            # kg, (0, 1]
  tip_offset: 0.045     # m, (0, 0.3]: tip distance beyond the workspace centre along the pen axis

paper:
  normal: [-1.0, 0.0, 0.0]   # 3-vector, non-zero: paper normal pointing towards the pen (world frame)
  c0: 0.05              # N, [0, 10]: Coulomb friction of the paper on the tip
  cv: 0.5               # N s/m, [0, 100]: viscous friction
  normal_force: 0.5     # N, [0, 50]: desired normal force on the paper
  eps_v: 0.001          # m/s, (0, 1]: regularisation of v/|v|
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
  W_w:                  # 6x6 symmetric PSD wrench weight of R_j (eq. 13), list of rows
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
  solver: auto          # auto | fast | cvxpy | daqp (auto: fast for pyramid, cvxpy for cone)
