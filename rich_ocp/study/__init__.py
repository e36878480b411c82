"""Studies built on the stages: the paper's claims tested, and what lies beyond the paper.

* :mod:`.claims` — every claim one entry (statement, measurement, named threshold, verdict,
  figure), the claims table and the sensitivity study;
* :mod:`.hypothesis`, :mod:`.minimal_fig2` — the hypothesis as the paper states it (Sec. I,
  Fig. 2): constant active forces with and without a reaction, minimal and in the hand;
* :mod:`.disturbance` — the writing controller under pulses (closed loop, with and without RICH);
* :mod:`.xi_balance` — the measured palm force taken apart (eq. 6 and the rest);
* :mod:`.grasp_task` — the grasp chosen for the writing task, against the static Q_g;
* :mod:`.sweep` — parameter sweeps, one job per config point (``docs/sweep.md``).

In: the config, the stages' outputs (``results/workspace``, ``grasp``, ``sim``, ``ocp``).
Out: tables and JSON under ``results/claims``, ``hypothesis``, ``disturbance``,
``grasp_task``, ``sweep``; the figures (:mod:`rich_ocp.figures`) draw them.
"""
