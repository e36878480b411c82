"""CasADi trajectory optimisation of the writing hand with finger and pen dynamics.

The paper's future work: the grasping forces from the dynamics of the fingers and the pen
instead of the per-step quasi-static LP. Layers, one module each:

* :mod:`.problem` — the model (pen path and pose map, closed-form pen Newton–Euler, sticking
  contacts, start posture, finger dynamics by recursive Newton–Euler), no transcription;
* :mod:`.transcription` — direct collocation (default; minimal coordinates, inverse
  dynamics, Legendre/Radau) and multiple shooting (forward dynamics, RK4) into a
  stage-structured NLP;
* :mod:`.nlp` — the stage-structured NLP with exact derivatives assembled from per-stage
  functions, compiled into one cached library (:mod:`rich_ocp.core.codegen`);
* :mod:`.guess` — initial guesses (the RICH-LP run, or the per-node force LP);
* :mod:`.solver` — IPOPT (reference) and FATROP, progress logging;
* :mod:`.dense` — the optimum sampled on a fine grid (a replay's feedforward and reference);
* :mod:`.verify` — independent checks (pen Newton–Euler, sticking by numpy kinematics,
  friction, rest conditions, fine re-integration in MuJoCo and with the Lagrangian model);
* :mod:`.compare` — the OCP against the per-step LP;
* :mod:`.margin` — the plan's friction margin and normal-force floor on a dense grid;
* :mod:`.mpc` — the receding-horizon window of the plan, its solvers and warm start;
* :mod:`.stage` — ``rich-ocp ocp``; :mod:`.mpc_stage` — ``rich-ocp mpc`` (the windows re-solved
  in MuJoCo hand mode): the only modules that use the simulation package.

World frame = palm frame, SI units, every force is the force applied **to the pen**.
"""

from rich_ocp.ocp.dense import DenseTrajectory, dense_trajectory
from rich_ocp.ocp.problem import OCPError, PenPath, Problem, build_problem
from rich_ocp.ocp.solver import SolveResult, solve
from rich_ocp.ocp.transcription import Collocation, Shooting, make_transcription

__all__ = ["OCPError", "PenPath", "Problem", "build_problem", "make_transcription", "Collocation", "Shooting",
           "solve", "SolveResult", "dense_trajectory", "DenseTrajectory"]
