# The paper's four-fingered hand, Allegro-sized. One source of truth: rich_ocp.model.hand builds
# both the MuJoCo model (MjSpec) and the CasADi kinematics/dynamics from this file.
#
# Frames: the world frame is the palm frame. x = palm normal (out of the palm front, the
# grasping side), y = lateral (ring -> index -> thumb side is +y), z = along the fingers.
# Each finger is a chain of 4 bodies. Body k carries joint k at its origin (axis in the body
# frame) and a link (capsule) along its local +z of length `length`; body k+1 sits at the end
# of link k. The fingertip sphere is centred at the end of link 4. Link inertia: uniform solid
# cylinder of the link's radius and length (computed by rich_ocp.model.hand, used by both models).
# Joint limits are Table I of the paper (degrees only in keys that say so).
name: rich_hand
palm:
  center: [0.0, 0.0, 0.0475]      # m, palm box centre
  half_size: [0.012, 0.056, 0.0475]  # m, palm box half extents (thickness, width, height)
  mass: 0.4                        # kg
internal_link:                     # the link that touches the pen (the paper's p_r)
  finger: index                    # a sphere on the palm centred at this finger's base joint
  radius: 0.012                    # m
joint_defaults:
  armature: 0.0                    # kg m^2, joint armature (in both models)
  damping: 0.0                     # N m s/rad, passive joint damping (MuJoCo only; not in M, C, g)
  torque_limit: 0.7                # N m, actuator torque range [-limit, limit]
link_radius: 0.0098                # m, capsule radius of every link
tip_radius: 0.012                  # m, fingertip sphere radius
fingers:
  - name: thumb
    base_pos: [0.012, 0.050, 0.065]   # m, in the palm frame
    base_euler_deg: [-90.0, 0.0, 0.0] # intrinsic x-y-z; here local z = +y (thumb sideways), local x = +x
    joints:
      - {axis: [0, -1, 0], limits_deg: [-110, 10], length: 0.018, mass: 0.012}  # swings the thumb in front of the palm (about world z)
      - {axis: [1, 0, 0], limits_deg: [-45, 45], length: 0.050, mass: 0.060}   # tilts it towards the fingers
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.040, mass: 0.040}   # flexion
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.044, mass: 0.035}   # flexion
  - name: index
    base_pos: [0.0, 0.0435, 0.095]
    base_euler_deg: [0.0, 0.0, 0.0]
    joints:
      - {axis: [1, 0, 0], limits_deg: [-30, 30], length: 0.0164, mass: 0.010}  # abduction (about the palm normal)
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.054, mass: 0.065}   # flexion towards +x
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.038, mass: 0.040}
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.044, mass: 0.035}
  - name: middle
    base_pos: [0.0, 0.0, 0.095]
    base_euler_deg: [0.0, 0.0, 0.0]
    joints:
      - {axis: [1, 0, 0], limits_deg: [-30, 30], length: 0.0164, mass: 0.010}
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.054, mass: 0.065}
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.038, mass: 0.040}
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.044, mass: 0.035}
  - name: ring
    base_pos: [0.0, -0.0435, 0.095]
    base_euler_deg: [0.0, 0.0, 0.0]
    joints:
      - {axis: [1, 0, 0], limits_deg: [-30, 30], length: 0.0164, mass: 0.010}
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.054, mass: 0.065}
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.038, mass: 0.040}
      - {axis: [0, 1, 0], limits_deg: [-10, 80], length: 0.044, mass: 0.035}
