"""The `rich-ocp` command line: one subcommand per pipeline stage.

Thin by design: parse the arguments, load and validate the config, call the stage's
library function with a typed `Config`, and publish its outputs atomically. Stage modules
are imported lazily inside their subcommand, so `rich-ocp schema` (and the Snakefile,
which imports `STAGES`) never pays for MuJoCo or CasADi.

Adding a stage (see docs/design.md, "Adding a stage")::

    @stage("grasp", help="grasp-quality samples (Fig. 5)",
           blocks=("seed", "hand", "pen", "friction", "grasp"),
           default_out="results/grasp")
    def _grasp(args, cfg, out_dir):
        from rich_ocp import grasp
        return grasp.run(cfg, out_dir, workspace_dir=args.workspace)

with an optional `arguments=` callback adding the stage's own options. `blocks` lists every
top-level config entry the stage reads: Snakemake passes exactly those (so it reruns the
stage when one of them changes) and the stage sees every other block as an error.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich_ocp import config as C
from rich_ocp.core.errors import UserError

log = logging.getLogger("rich_ocp")

StageFn = Callable[[argparse.Namespace, C.Config, Path], "dict[str, Any] | None"]


@dataclass(frozen=True)
class Stage:
    """A CLI subcommand that runs one pipeline stage."""

    name: str
    help: str
    blocks: tuple[str, ...]
    fn: StageFn
    default_out: str
    group: str | None = None  # e.g. "figure": invoked as `rich-ocp figure <name>`
    arguments: Callable[[argparse.ArgumentParser], None] | None = None


STAGES: dict[str, Stage] = {}
GROUPS: dict[str, str] = {"figure": "make a figure of the paper (PNG, PDF and the plotted data as CSV)"}


def stage(
    name: str,
    *,
    help: str,  # noqa: A002
    blocks: Sequence[str],
    default_out: str,
    group: str | None = None,
    arguments: Callable[[argparse.ArgumentParser], None] | None = None,
) -> Callable[[StageFn], StageFn]:
    """Register a stage subcommand (decorator). Names are unique across groups."""

    def deco(fn: StageFn) -> StageFn:
        if name in STAGES:
            raise ValueError(f"stage {name!r} registered twice")
        C.select_blocks(C.Config(), blocks)  # fails early on a misspelt block name
        STAGES[name] = Stage(name, help, tuple(blocks), fn, default_out, group, arguments)
        return fn

    return deco


def stage_blocks(name: str) -> tuple[str, ...]:
    """The config entries stage `name` reads (used by workflow/rules/common.smk)."""
    return STAGES[name].blocks


# --------------------------------------------------------------------------------------
# Stages
# --------------------------------------------------------------------------------------
@stage(
    "workspace",
    help="common-workspace search and pen registration (Sec. III-A, Fig. 4)",
    blocks=("seed", "hand", "pen", "paper", "workspace"),
    default_out="results/workspace",
)
def _workspace(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp import workspace

    return workspace.run(cfg, out_dir)


def _workspace_dir_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workspace",
        type=Path,
        default=Path("results/workspace"),
        metavar="DIR",
        help="directory with the workspace stage's registration.json (default: %(default)s)",
    )


@stage(
    "fig4",
    group="figure",
    help="Fig. 4: finger workspaces, the common workspace and the registered pen",
    blocks=("hand", "pen", "workspace"),
    default_out="results/figures",
    arguments=_workspace_dir_arg,
)
def _fig4(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig4

    return fig4.make(args.workspace, out_dir, cfg)


def _hand_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workspace",
        type=Path,
        default=None,
        metavar="DIR",
        help="directory with the workspace stage's registration.json; when given, scene.xml "
        "(hand + registered pen + paper) is written beside hand.xml (default: hand.xml only)",
    )


@stage(
    "hand",
    help="write the MuJoCo model built from the hand description (hand.xml, scene.xml)",
    blocks=("hand", "paper"),
    default_out="results/hand",
    arguments=_hand_args,
)
def _hand(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.model import hand

    return hand.export_models(cfg, out_dir, args.workspace)


@stage(
    "grasp",
    help="grasp-quality search: contact samples, collision filter, Q_g with and without RICH (Sec. III-B)",
    blocks=("seed", "hand", "pen", "paper", "friction", "wrench", "grasp"),
    default_out="results/grasp",
    arguments=_workspace_dir_arg,
)
def _grasp(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp import grasp

    return grasp.run(cfg, out_dir, workspace_dir=args.workspace)


def _fig5_args(p: argparse.ArgumentParser) -> None:
    _workspace_dir_arg(p)
    p.add_argument(
        "--grasp",
        type=Path,
        default=Path("results/grasp"),
        metavar="DIR",
        help="directory with the grasp stage's samples.csv and summary.json (default: %(default)s)",
    )


@stage(
    "fig5",
    group="figure",
    help="Fig. 5: finger forces, achievable wrenches, Q_g per sample, the optimum on the pen, RICH vs no RICH",
    blocks=("hand", "grasp"),
    default_out="results/figures",
    arguments=_fig5_args,
)
def _fig5(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig5

    return fig5.make(args.grasp, args.workspace, out_dir, cfg)


def _path_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--path", required=True, metavar="NAME", help="name of an entry of the config's paths: list")


def _registration_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--registration", type=Path, default=Path("results/workspace/registration.json"), metavar="FILE",
                   help="pen registration of the workspace stage (default: %(default)s)")


def _registration_and_grasp_args(p: argparse.ArgumentParser) -> None:
    """``--registration`` (the workspace stage's) and ``--grasp`` (the grasp stage's optimum)."""
    _registration_arg(p)
    p.add_argument("--grasp", type=Path, default=None, metavar="FILE",
                   help="grasp-stage summary.json whose optimal contacts are used (default: the registration's "
                   "nominal contacts)")


def _simulate_args(p: argparse.ArgumentParser) -> None:
    _path_arg(p)
    p.add_argument("--mode", choices=("object", "hand"), default="object",
                   help="object: free pen with the LP's forces applied; hand: torque-controlled hand (default: %(default)s)")
    p.add_argument("--variant", choices=("rich", "norich"), default="rich",
                   help="controller with or without the RICH reduction (default: %(default)s)")
    _registration_and_grasp_args(p)


@stage(
    "simulate",
    help="write a path in MuJoCo with the per-step RICH force LP (object or hand mode)",
    blocks=("hand", "paper", "friction", "wrench", "sim", "writing", "paths"),
    default_out="results/sim/{path}",
    arguments=_simulate_args,
)
def _simulate(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.sim import stage

    return stage.run(cfg, out_dir, path=args.path, mode=args.mode, variant=args.variant,
                     registration=args.registration, grasp=args.grasp)


def _ocp_args(p: argparse.ArgumentParser) -> None:
    _path_arg(p)
    _registration_and_grasp_args(p)
    p.add_argument("--sim", type=Path, default=None, metavar="DIR",
                   help="the path's simulation directory (LP runs) for comparison.csv (default: no comparison)")
    p.add_argument("--guess-csv", type=Path, default=None, metavar="FILE",
                   help="LP run for ocp.guess: lp_run (default: <--sim>/object_rich.csv)")


@stage(
    "ocp",
    help="CasADi trajectory optimisation with finger and pen dynamics, verified and replayed in MuJoCo",
    blocks=("hand", "paper", "friction", "wrench", "sim", "writing", "paths", "ocp"),
    default_out="results/ocp/{path}",
    arguments=_ocp_args,
)
def _ocp(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.ocp import stage

    return stage.run(cfg, out_dir, path=args.path, registration=args.registration, grasp=args.grasp,
                     sim_dir=args.sim, guess_csv=args.guess_csv)


def _mpc_args(p: argparse.ArgumentParser) -> None:
    _path_arg(p)
    _registration_and_grasp_args(p)
    p.add_argument("--sim", type=Path, default=None, metavar="DIR",
                   help="the path's simulation directory: its hand_rich.csv gives the hand-mode LP's torque effort "
                   "(default: no comparison)")
    p.add_argument("--max-solves", type=int, default=None, metavar="N",
                   help="stop re-planning after N solves in the loop (the last plan runs on; default: every period)")


@stage(
    "mpc",
    help="receding-horizon re-planning of the OCP in MuJoCo hand mode (log.csv, solves.csv, summary.json)",
    blocks=("hand", "paper", "friction", "wrench", "sim", "writing", "paths", "ocp"),
    default_out="results/mpc/{path}",
    arguments=_mpc_args,
)
def _mpc(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.ocp import mpc_stage

    return mpc_stage.run(cfg, out_dir, path=args.path, registration=args.registration, grasp=args.grasp,
                         sim_dir=args.sim, max_solves=args.max_solves)


def _ocp_margin_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--paths", nargs="+", default=["triangle", "logo"], metavar="NAME",
                   help="entries of the config's paths: list (default: %(default)s)")
    p.add_argument("--margins", nargs="+", type=float, default=[0.0, 0.25, 0.5, 1.0, 2.0], metavar="N",
                   help="friction margins ocp.min_friction_margin_N [N] (default: %(default)s)")
    _registration_and_grasp_args(p)
    p.add_argument("--sim", type=Path, default=None, metavar="DIR",
                   help="the simulation directory (<DIR>/<path>/object_rich.csv for ocp.guess: lp_run; default: "
                   "the per-node LP guess)")


@stage("ocp-margin", help="the price of robustness: the OCP's torque effort at several friction margins (table.csv)",
       blocks=("hand", "paper", "friction", "wrench", "sim", "writing", "paths", "ocp"),
       default_out="results/ocp_margin", arguments=_ocp_margin_args)
def _ocp_margin(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.ocp import stage

    return stage.margin_study(cfg, out_dir, paths=args.paths, margins=args.margins, registration=args.registration,
                              grasp=args.grasp, sim_dir=args.sim)


def _fig_ocp_margin_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--study", type=Path, default=Path("results/ocp_margin"), metavar="DIR",
                   help="the ocp-margin stage's directory (table.csv) (default: %(default)s)")


@stage("fig_ocp_margin", group="figure", help="the price of robustness: the OCP's torque effort against the friction "
       "margin", blocks=("friction", "ocp"), default_out="results/figures", arguments=_fig_ocp_margin_args)
def _fig_ocp_margin(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig_ocp_margin

    return fig_ocp_margin.make(args.study, out_dir, cfg)


def _fig_ocp_args(p: argparse.ArgumentParser) -> None:
    _workspace_dir_arg(p)
    p.add_argument("--ocp", type=Path, required=True, metavar="DIR",
                   help="the path's OCP directory (solution.csv, summary.json, replay.csv)")
    p.add_argument("--sim", type=Path, required=True, metavar="DIR",
                   help="the path's simulation directory with the LP runs")


@stage("fig_ocp", group="figure", help="the trajectory optimisation vs the per-step LP: forces, torques, "
       "palm reaction, drawn paths", blocks=("paper", "sim"), default_out="results/figures",
       arguments=_fig_ocp_args)
def _fig_ocp(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig_ocp

    return fig_ocp.make(args.ocp, args.sim, args.workspace, out_dir, cfg)


def _stage_inputs_args(p: argparse.ArgumentParser) -> None:
    _registration_and_grasp_args(p)


@stage(
    "disturbance",
    help="closed loop under disturbance: the largest force pulse the writing pen survives under the per-step LP "
    "with and without RICH (the same physics; not the paper's Fig. 2 experiment)",
    blocks=("hand", "paper", "friction", "wrench", "sim", "writing", "paths", "disturbance"),
    default_out="results/disturbance",
    arguments=_stage_inputs_args,
)
def _disturbance(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.study import disturbance

    return disturbance.run(cfg, out_dir, registration=args.registration, grasp=args.grasp)


def _robustness_args(p: argparse.ArgumentParser) -> None:
    _path_arg(p)
    _registration_and_grasp_args(p)
    p.add_argument("--sim", type=Path, default=None, metavar="DIR",
                   help="the path's simulation directory (object_rich.csv for ocp.guess: lp_run; default: the "
                   "per-node LP guess)")


@stage(
    "robustness",
    help="model error: the hand-mode RICH LP, the OCP replay and the MPC writing a path on a plant that differs "
    "from their model (pen mass, friction, pen radius, contact positions, torque noise; model_error.csv) and under "
    "the disturbance pulses (pulses.csv)",
    blocks=("seed", "hand", "paper", "friction", "wrench", "sim", "writing", "paths", "ocp", "disturbance",
            "robustness"),
    default_out="results/robustness/{path}",
    arguments=_robustness_args,
)
def _robustness(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.study import robustness

    return robustness.run(cfg, out_dir, path=args.path, registration=args.registration, grasp=args.grasp,
                          seed=int(cfg.seed), sim_dir=args.sim)


def _fig_robustness_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robustness", type=Path, required=True, metavar="DIR",
                   help="the robustness stage's directory of a path (pulses.csv, model_error.csv)")


@stage("fig_robustness", group="figure", help="every controller under pushes and model error: the largest pulse "
       "survived per direction and the model-error table", blocks=("disturbance",), default_out="results/figures",
       arguments=_fig_robustness_args)
def _fig_robustness(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig_robustness

    return fig_robustness.make(args.robustness, out_dir, cfg)


def _fig_disturbance_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--disturbance", type=Path, required=True, metavar="DIR",
                   help="the disturbance stage's directory (table.csv, trials.csv)")


@stage("fig_disturbance", group="figure", help="the largest survivable disturbance pulse, with and without RICH",
       blocks=("disturbance",), default_out="results/figures", arguments=_fig_disturbance_args)
def _fig_disturbance(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig_disturbance

    return fig_disturbance.make(args.disturbance, out_dir, cfg)


@stage(
    "hypothesis",
    help="the hypothesis as the paper states it (Sec. I, Fig. 2): a minimal MuJoCo model (one constant active "
    "force and a reaction against two active forces) and the writing hand with frozen fingertip forces, with and "
    "without the palm contact",
    blocks=("hand", "paper", "friction", "wrench", "sim", "writing", "paths", "hypothesis"),
    default_out="results/hypothesis",
    arguments=_stage_inputs_args,
)
def _hypothesis(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.study import hypothesis

    return hypothesis.run(cfg, out_dir, registration=args.registration, grasp=args.grasp)


def _fig2_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--hypothesis", type=Path, required=True, metavar="DIR",
                   help="the hypothesis stage's directory (minimal_ramp.csv, minimal_pulses.csv, sweep.csv, ...)")


@stage("fig2", group="figure", help="Fig. 2: one constant active force and a reaction against two active forces, "
       "measured in MuJoCo with the prediction drawn over it, and the writing hand's frozen grip",
       blocks=("hypothesis",), default_out="results/figures", arguments=_fig2_args)
def _fig2(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig2

    return fig2.make(args.hypothesis, out_dir, cfg)


@stage(
    "claims-sensitivity",
    help="the force saving of RICH under changed c_max, paper force, pen mass, speed and LP objective "
    "(quick object-mode runs)",
    blocks=("hand", "paper", "friction", "wrench", "sim", "writing", "paths", "claims"),
    default_out="results/claims/sensitivity",
    arguments=_stage_inputs_args,
)
def _claims_sensitivity(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.study import claims

    return claims.run_sensitivity(cfg, out_dir, registration=args.registration, grasp=args.grasp)


def _claims_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sim", type=Path, action="append", required=True, metavar="DIR",
                   help="a path's simulation directory (results/sim/<path>); repeat for several paths")
    p.add_argument("--modes", default="object,hand", metavar="LIST",
                   help="comma-separated modes whose rich and norich runs each --sim holds (default: %(default)s)")
    p.add_argument("--grasp", type=Path, default=None, metavar="DIR",
                   help="the grasp stage's directory (summary.json); default: no grasp claims")
    p.add_argument("--disturbance", type=Path, default=None, metavar="DIR",
                   help="the disturbance stage's directory (table.csv); default: no disturbance claim")
    p.add_argument("--ocp", type=Path, default=None, metavar="DIR",
                   help="a path's OCP directory (summary.json, comparison.csv); default: no OCP claim")
    p.add_argument("--sensitivity", type=Path, default=None, metavar="DIR",
                   help="the claims-sensitivity stage's directory (sensitivity.csv); default: none")
    p.add_argument("--hypothesis", type=Path, default=None, metavar="DIR",
                   help="the Fig. 2 hypothesis directory (table.csv: mode, variant, direction, max_pulse_N); "
                   "default: no Fig. 2 claim")
    p.add_argument("--grasp-task", type=Path, default=None, metavar="DIR",
                   help="the grasp-task study's directory (summary.json); default: no grasp-task claim")
    p.add_argument("--robustness", type=Path, default=None, metavar="DIR",
                   help="a path's robustness directory (summary.json); default: no closed-loop optimal-control claim")


@stage(
    "claims",
    help="the paper's claims one by one: force decomposition, the palm force taken apart, verdicts, headline "
    "numbers",
    blocks=("sim", "wrench", "claims"),
    default_out="results/claims",
    arguments=_claims_args,
)
def _claims(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.study import claims

    return claims.run(cfg, out_dir, sim_dirs=args.sim, modes=_modes(args), grasp_dir=args.grasp, disturbance_dir=args.disturbance,
                      ocp_dir=args.ocp, sensitivity_dir=args.sensitivity, hypothesis_dir=args.hypothesis,
                      grasp_task_dir=args.grasp_task, robustness_dir=args.robustness)


def _fig_claims_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--claims", type=Path, required=True, metavar="DIR",
                   help="the claims stage's directory (savings.csv, force_decomposition.csv)")


@stage("fig_claims", group="figure", help="RICH's force saving: total, manipulation and internal parts, and its "
       "sensitivity", blocks=("claims",), default_out="results/figures", arguments=_fig_claims_args)
def _fig_claims(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig_claims

    return fig_claims.make(args.claims, out_dir, cfg)


def _writing_fig_args(p: argparse.ArgumentParser) -> None:
    _workspace_dir_arg(p)
    p.add_argument("--sim", type=Path, required=True, metavar="DIR",
                   help="the path's simulation directory with <mode>_rich.csv and <mode>_norich.csv")
    p.add_argument("--modes", default="object", metavar="LIST",
                   help="comma-separated simulation modes, one figure row each: object, hand (default: %(default)s)")


def _modes(args: argparse.Namespace) -> list[str]:
    return [m.strip() for m in args.modes.split(",") if m.strip()]


@stage("fig7", group="figure", help="Fig. 7: the triangle, finger forces with and without RICH, the reaction force",
       blocks=("paper", "sim"), default_out="results/figures", arguments=_writing_fig_args)
def _fig7(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig7

    return fig7.make(args.sim, args.workspace, out_dir, cfg, _modes(args))


@stage("fig8", group="figure", help="Fig. 8: the logo, finger forces with and without RICH, the reaction force",
       blocks=("paper", "sim"), default_out="results/figures", arguments=_writing_fig_args)
def _fig8(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig8

    return fig8.make(args.sim, args.workspace, out_dir, cfg, _modes(args))


def _render_args(p: argparse.ArgumentParser, fig6: bool = False) -> None:
    _workspace_dir_arg(p)
    if fig6:
        p.add_argument("--triangle", type=Path, required=True, metavar="DIR", help="simulation directory of panel (a)")
        p.add_argument("--logo", type=Path, required=True, metavar="DIR", help="simulation directory of panel (b)")
    else:
        p.add_argument("--sim", type=Path, required=True, metavar="DIR",
                       help="simulation directory with <mode>_<variant>.csv and <mode>_<variant>_frames.npz")
    p.add_argument("--mode", choices=("object", "hand"), default="hand", help="simulation mode (default: %(default)s)")
    p.add_argument("--variant", choices=("rich", "norich"), default="rich", help="controller variant (default: %(default)s)")


@stage("fig6", group="figure", help="Fig. 6: offscreen MuJoCo renders of the hand writing the triangle and the logo",
       blocks=("hand", "paper", "friction", "sim", "render"), default_out="results/figures",
       arguments=lambda p: _render_args(p, fig6=True))
def _fig6(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig6

    return fig6.make({"triangle": args.triangle, "logo": args.logo}, args.workspace, out_dir, cfg,
                     args.mode, args.variant)


@stage("render", help="mp4 video of a simulation run from its recorded poses, with the ink (frame rate, size, "
       "quality: the render block)", blocks=("hand", "paper", "friction", "sim", "render"), default_out="results/video", arguments=_render_args)
def _render(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig6

    return fig6.video(args.sim, args.workspace, out_dir, cfg, args.mode, args.variant)


def _grasp_task_select_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--grasp", type=Path, default=Path("results/grasp"), metavar="DIR",
                   help="the grasp stage's directory (samples.csv, candidates.csv, summary.json) (default: %(default)s)")


@stage("grasp-task-select", help="the grasps of the grasp-task study: the holdable grasps with the largest Q_g and "
       "random holdable ones (selection.csv, grasps/<point>.json)", blocks=("seed", "grasp_task"),
       default_out="results/grasp_task", arguments=_grasp_task_select_args)
def _grasp_task_select(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.study import grasp_task

    return grasp_task.run_select(cfg, out_dir, grasp_dir=args.grasp)


def _grasp_task_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--point", required=True, metavar="ID", help="the study's point: top01, top02, ..., rnd01, ...")
    p.add_argument("--grasp", type=Path, default=None, metavar="FILE",
                   help="the point's grasp (grasp-task-select's grasps/<point>.json; default: "
                   "results/grasp_task/grasps/<point>.json)")
    _registration_arg(p)


@stage("grasp-task", help="one grasp of the grasp-task study: the hand-mode RICH LP and the OCP on every path of "
       "grasp_task.paths (metrics.csv, point.json)",
       blocks=("hand", "paper", "friction", "wrench", "sim", "writing", "paths", "ocp", "grasp_task"),
       default_out="results/grasp_task/points/{point}", arguments=_grasp_task_args)
def _grasp_task(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.study import grasp_task

    grasp = args.grasp or Path("results/grasp_task/grasps") / f"{args.point}.json"
    return grasp_task.run_point(cfg, out_dir, point=args.point, grasp=grasp, registration=args.registration)


def _grasp_task_summary_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--study", type=Path, default=Path("results/grasp_task"), metavar="DIR",
                   help="the study's directory (selection.csv, points/<point>/metrics.csv) (default: %(default)s)")


@stage("grasp-task-summary", help="the grasp-task study's table, Spearman correlations of Q_g with the costs of "
       "writing, and the task optimum (table.csv, spearman.csv, summary.json)", blocks=("seed", "ocp", "grasp_task"),
       default_out="results/grasp_task", arguments=_grasp_task_summary_args)
def _grasp_task_summary(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.study import grasp_task

    return grasp_task.run_summary(cfg, out_dir, study_dir=args.study)


def _fig_grasp_task_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--study", type=Path, required=True, metavar="DIR",
                   help="the grasp-task study's directory (table.csv, summary.json)")


@stage("fig_grasp_task", group="figure", help="Q_g against the torque effort of writing, per grasp and path, with "
       "the Q_g optimum and the task optimum", blocks=("grasp_task",), default_out="results/figures",
       arguments=_fig_grasp_task_args)
def _fig_grasp_task(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import fig_grasp_task

    return fig_grasp_task.make(args.study, out_dir, cfg)


def _sweep_summary_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--points", type=Path, required=True, metavar="DIR",
                   help="the sweep's points directory (results/sweep/<hash>/points) with <id>/grasp/summary.json")
    p.add_argument("--hash", default=None, metavar="HASH",
                   help="fail unless the config's sweep has this hash (the <hash> of its results directory)")


@stage("sweep-summary", help="summary table (summary.csv) and figure of a parameter sweep (the sweep: block)",
       # the blocks of every stage a sweep may run (rich_ocp.study.sweep.ALL_SWEPT_STAGES), and the sweep
       blocks=tuple(dict.fromkeys(b for st in ("workspace", "grasp", "simulate") for b in STAGES[st].blocks))
       + ("sweep",),
       default_out="results/sweep", arguments=_sweep_summary_args)
def _sweep_summary(args: argparse.Namespace, cfg: C.Config, out_dir: Path) -> dict[str, Any] | None:
    from rich_ocp.figures import sweep as sweep_figure
    from rich_ocp.study import sweep

    blocks = {st: stage_blocks(st) for st in sweep.ALL_SWEPT_STAGES}
    return sweep.run_summary(cfg, out_dir, args.points, blocks, expect_hash=args.hash, plot=sweep_figure.make)


# --------------------------------------------------------------------------------------
# Parser
# --------------------------------------------------------------------------------------
def _common_options() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("configuration and output")
    g.add_argument(
        "--config",
        dest="config_files",
        action="append",
        type=Path,
        metavar="FILE",
        help=f"YAML/JSON config file; repeatable, later files override earlier ones "
        f"(default: {C.DEFAULT_CONFIG_PATH} if it exists, else the built-in defaults)",
    )
    g.add_argument(
        "--config-json",
        metavar="JSON",
        help="a JSON object merged after the files (Snakemake passes the stage's blocks this way)",
    )
    g.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one value, merged last, e.g. --set friction.mu=0.8 "
        "(YAML value: --set 'hand.writing_fingers=[thumb, index, ring]'); repeatable",
    )
    g.add_argument("--out", type=Path, metavar="DIR", help="output directory (default: the stage's, given in the description above)")
    v = p.add_argument_group("logging")
    v.add_argument("-v", "--verbose", action="count", default=0, help="more log output (debug)")
    v.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors; no progress")
    return p


class _VersionAction(argparse.Action):
    """``--version``: the provenance record (rich_ocp/core/provenance.py), computed only when asked."""

    def __call__(self, parser, namespace, values, option_string=None):  # noqa: D102
        from rich_ocp.core import provenance

        rec = provenance.record()
        dirty = {True: " (dirty)", False: "", None: " (dirty: unknown)"}[rec["dirty"]]
        lines = [f"rich-ocp {rec['version']}", f"commit {rec['commit']}{dirty}", f"uv.lock sha256 {rec['uv_lock_sha256']}"]
        lines += [f"{k} {v}" for k, v in rec["libraries"].items()]
        ar = rec["arithmetic"]
        lines += [f"cpu {ar['cpu']} ({ar['machine']})",
                  "numpy simd baseline " + " ".join(ar["numpy_simd"]["baseline"])
                  + "; dispatch " + " ".join(ar["numpy_simd"]["found"])]
        lines += [f"blas {b['internal_api']} {b['version']} kernel {b['architecture']} ({b['file']})" for b in ar["blas"]]
        print("\n".join(lines))
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rich-ocp",
        description="RICH robotic handwriting: run one pipeline stage (Snakemake chains them).",
    )
    parser.add_argument("--version", action=_VersionAction, nargs=0,
                        help="print the package version, git commit, uv.lock hash, library versions, CPU, SIMD and BLAS kernels, and exit")
    subs = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    sp = subs.add_parser("schema", help="print or write the JSON schema of the configuration")
    sp.add_argument("--out", type=Path, metavar="FILE", help="write the schema to FILE instead of stdout")
    sp.add_argument(
        "--check",
        type=Path,
        metavar="FILE",
        help="exit 1 if FILE differs from the generated schema (e.g. configs/schema.json)",
    )
    sp.set_defaults(handler=_cmd_schema)

    sp = subs.add_parser("show-config", help="print the merged, validated configuration as YAML",
                         parents=[_common_options()])
    sp.set_defaults(handler=_cmd_show_config)

    common = _common_options()
    group_subs: dict[str, Any] = {}
    for st in STAGES.values():
        if st.group is None:
            container = subs
        else:
            if st.group not in group_subs:
                gp = subs.add_parser(st.group, help=GROUPS.get(st.group, st.group))
                group_subs[st.group] = gp.add_subparsers(dest="item", metavar=st.group.upper(), required=True)
            container = group_subs[st.group]
        sp = container.add_parser(
            st.name,
            help=st.help,
            description=f"{st.help}. Reads config: {', '.join(st.blocks) or 'nothing'}. "
            f"Default output directory: {st.default_out}.",
            parents=[common],
        )
        if st.arguments is not None:
            st.arguments(sp)
        sp.set_defaults(handler=_run_stage, stage=st)
    return parser


# --------------------------------------------------------------------------------------
# Handlers
# --------------------------------------------------------------------------------------
def config_from_args(args: argparse.Namespace) -> C.Config:
    """Files (default configs/config.yaml if present), then --config-json, then --set."""
    files = args.config_files
    if files is None:
        files = [C.DEFAULT_CONFIG_PATH] if C.DEFAULT_CONFIG_PATH.exists() else []
    data = C.merged_dict(files)
    if args.config_json:
        try:
            extra = json.loads(args.config_json)
        except json.JSONDecodeError as exc:
            raise C.ConfigError(f"--config-json is not valid JSON: {exc}") from None
        if not isinstance(extra, dict):
            raise C.ConfigError("--config-json must be a JSON object")
        data = C.deep_merge(data, extra)
    data = C.deep_merge(data, C.parse_overrides(args.overrides))
    return C.from_dict(data)


def _cmd_schema(args: argparse.Namespace) -> int:
    text = C.schema_text()
    if args.check is not None:
        current = args.check.read_text(encoding="utf-8") if args.check.exists() else ""
        if current != text:
            print(f"{args.check} differs from the schema generated from rich_ocp/config/; "
                  f"run: rich-ocp schema --out {args.check}", file=sys.stderr)
            return 1
        return 0
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding="utf-8")
        log.info("wrote %s", args.out)
    else:
        sys.stdout.write(text)
    return 0


def _cmd_show_config(args: argparse.Namespace) -> int:
    import yaml

    cfg = config_from_args(args)
    sys.stdout.write(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    return 0


def _run_stage(args: argparse.Namespace) -> int:
    from rich_ocp.core.io import atomic_outputs

    st: Stage = args.stage
    cfg = C.restrict(config_from_args(args), st.blocks, st.name)
    out_dir = args.out if args.out is not None else Path(st.default_out.format(**vars(args)))
    log.info("%s: writing to %s", st.name, out_dir)
    t0 = time.perf_counter()
    with atomic_outputs(out_dir) as tmp:
        summary = _published_paths(st.fn(args, cfg, tmp), tmp, out_dir)
        _stamp_outputs(tmp, st, cfg)
    log.info("%s: done in %.1f s", st.name, time.perf_counter() - t0)
    if summary is not None and not args.quiet:
        from rich_ocp.core.io import to_jsonable

        print(json.dumps(to_jsonable(summary), sort_keys=True))
    if isinstance(summary, dict) and summary.get("status_code"):
        # a run that failed (e.g. the simulated pen was dropped): outputs are kept for inspection
        print(f"error: {st.name} failed: {summary.get('status')}: {summary.get('failure_reason', '')}",
              file=sys.stderr)
        return 3
    return 0


def _stamp_outputs(tmp: Path, st: Stage, cfg: C.Config) -> None:
    """Provenance in the outputs (rich_ocp/core/provenance.py): every JSON object gets the ``run``
    key (provenance, and the timing fields moved there); a figure's CSVs get the comment line."""
    from rich_ocp.core import provenance
    from rich_ocp.core.io import write_json

    prov = provenance.record(st.name, C.select_blocks(cfg, st.blocks))
    for p in sorted(tmp.rglob("*.json")):
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(data, dict):
            write_json(p, provenance.finalize_json(data, prov))
    if st.group == "figure":
        header = provenance.csv_header(prov)
        for p in sorted(tmp.rglob("*.csv")):
            p.write_text(header + p.read_text(encoding="utf-8"), encoding="utf-8")


def _published_paths(obj: Any, tmp: Path, out_dir: Path) -> Any:
    """Rewrite paths inside the temporary directory in a stage's summary to their final place."""
    if isinstance(obj, dict):
        return {k: _published_paths(v, tmp, out_dir) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_published_paths(v, tmp, out_dir) for v in obj)
    if isinstance(obj, (str, Path)):
        p = Path(obj)
        if p == tmp or tmp in p.parents:
            out = out_dir / p.relative_to(tmp)
            return out if isinstance(obj, Path) else str(out)
    return obj


def _setup_logging(args: argparse.Namespace) -> None:
    verbose = getattr(args, "verbose", 0)
    quiet = getattr(args, "quiet", False)
    level = logging.WARNING if quiet else (logging.DEBUG if verbose else logging.INFO)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `rich-ocp` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(args)
    try:
        return args.handler(args)
    except UserError as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return int(getattr(exc, "exit_code", 2))
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
