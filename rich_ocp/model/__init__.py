"""The hand and the pen (paper Sec. III, Table I; Sec. II, eqs. 2 and 15–17).

* :mod:`.hand` — one parametric description of the hand (``configs/hand/``) that becomes the
  MuJoCo model (``mujoco.MjSpec``) and the CasADi/numpy kinematics and dynamics;
* :mod:`.kinematics` — a finger chain's frames, point Jacobian, J̇q̇ and recursive
  Newton–Euler, evaluated with numpy or CasADi from the same recursions;
* :mod:`.registration` — the pen's pose on the palm, as the workspace stage registers it;
* :mod:`.wrench` — the pen's pose map and the desired wrench ``w_d`` (eqs. 15–17).

In: the ``hand``, ``pen``, ``paper`` and ``wrench`` config blocks, ``registration.json``.
Out: models (MjSpec, :class:`~rich_ocp.model.hand.HandKinematics`), typed registration,
desired wrenches. Imports :mod:`rich_ocp.core` only.
"""
