/* Per-step force LP of RICH (eqs. 21-22), dense and small:
 *
 *     maximise d   subject to   M lambda - W d >= b      (m rows, lambda in R^3)
 *
 * solved exactly by the simplex method on its dual  max b'y  s.t.  [M'; W'] y = (0,0,0,1),
 * y >= 0  (phase 1 with artificials, Bland's rule: finite, no cycling), the primal solution
 * from the optimal basis' active rows: [M_B, -W_B] x = b_B (4x4, partial pivoting).
 * rich_lp4 returns RICH_LP_OPTIMAL with x = (lambda, d), or RICH_LP_INFEASIBLE /
 * RICH_LP_FAILED. The Python mirror is rich_ocp/sim/lp.py (the same algorithm, tested equal).
 */
#ifndef RICH_LP_H
#define RICH_LP_H

#define RICH_LP_MAXROWS 32
#define RICH_LP_OPTIMAL 1
#define RICH_LP_INFEASIBLE 0
#define RICH_LP_FAILED -1

int rich_lp4(int m, const double* M /* m x 3, row-major */, const double* W, const double* b, double* x);

/* the general form the above is an instance of: max g'x s.t. A x >= b, A m x 4 row-major */
int rich_lp(int m, const double* A, const double* b, const double* g, double* x);

/* second stage (sim.force_objective: margin_then_min_force): from the first stage's optimum x,
   the least total normal force sum_i c_r,i (rows 0, 6, 12 of M) with d >= d* - eps |d*|; x is
   replaced if it succeeds */
int rich_lp_min_force(int m, const double* M, const double* W, const double* b, double eps, double* x);

#endif
