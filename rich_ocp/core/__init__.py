"""The shared maths and plumbing below every stage; imports nothing else of ``rich_ocp``.

* :mod:`.rich` — the Reactional Internal Contact Hypothesis (paper Sec. II): the grasp
  matrices (eq. 3), the reaction's share ξ* and the compensated wrench (eqs. 4–8), the grasp
  quality (eqs. 10–14) and the per-step force LP (eqs. 18–22);
* :mod:`.qp` — the exact batched solver of the small projection QPs :mod:`.rich` needs;
* :mod:`.decide` — accept/reject tests decided away from rounding error
  (``docs/conventions.md``, "Decisions and tolerances");
* :mod:`.codegen` — compiled code (CasADi code generation, small C sources), cached on disk;
* :mod:`.errors`, :mod:`.io`, :mod:`.progress`, :mod:`.provenance`, :mod:`.resources` —
  the one-line user errors, atomic outputs and JSON, progress of long loops, the ``run`` key
  of every output, job resources from earlier runs.

In: numbers (numpy arrays, plain floats). Out: numbers, files written atomically.
"""
