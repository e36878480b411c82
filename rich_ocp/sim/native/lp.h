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

/* the layout of the solution x = (lambda, d) and of M's rows (rich_ocp/sim/schema.py
   LP_SOLUTION, LP_ROWS; tests/test_sim_layout.py checks they agree) */
#define RICH_LP_NLAM 3      /* entries of lambda = columns of M */
#define RICH_LP_D 3         /* x[RICH_LP_D] is the margin d */
#define RICH_LP_NX 4        /* entries of x */

#define RICH_LP_MAXROWS 32
#define RICH_LP_OPTIMAL 1
#define RICH_LP_INFEASIBLE 0
#define RICH_LP_FAILED -1
#define RICH_QP_MAXIT 200

int rich_lp4(int m, const double* M /* m x 3, row-major */, const double* W, const double* b, double* x);

/* the general form the above is an instance of: max g'x s.t. A x >= b, A m x 4 row-major */
int rich_lp(int m, const double* A, const double* b, const double* g, double* x);

/* second stage (sim.force_objective: margin_then_min_force): from the first stage's optimum x,
   the least total normal force sum_i c_r,i (rows 0, 6, 12 of M) with d >= d* - eps |d*|; x is
   replaced if it succeeds */
int rich_lp_min_force(int m, const double* M, const double* W, const double* b, double eps, double* x);

/* the tie-break: the per-step LP's optimum is a face when it is not unique (without RICH it
   usually is: the margin is limited by fewer rows than there are unknowns), and a simplex returns
   whichever vertex of it its pivots reach, so rounding picks the force. The unique solution
   returned instead is the least-norm point of the rows relaxed by delta from the optimum:

       lambda = argmin |lambda|^2  s.t.  M lambda >= b + W (d_floor)     (+ the extra row, if any)

   with d_floor = d* - delta (the margin LP) or the second stage's floor; since f = f0 + N lambda
   with N orthonormal and f0 orthogonal to N, it is also the least-norm force. rich_project3 is the
   dual active-set method of Goldfarb and Idnani for the Hessian I in R^3 (rows scaled to unit
   norm); it returns RICH_LP_OPTIMAL with z, RICH_LP_INFEASIBLE or RICH_LP_FAILED. */
int rich_project3(int m, const double* A /* m x 3, row-major */, const double* c, double* z);

/* the margin of lambda = x[0..2] over the rows with a weight: min_j (M_j lambda - b_j) / W_j */
double rich_lp_margin(int m, const double* M, const double* W, const double* b, const double* x);

/* the tie-break of the LP in x (its optimum): x[0..2] replaced by the least-norm lambda whose
   margin is at least d_floor (and, when extra_g is not NULL, with extra_g . lambda <= extra_h),
   x[3] by that lambda's margin; x is left alone when it fails */
int rich_lp_tie_break(int m, const double* M, const double* W, const double* b, double d_floor,
                      const double* extra_g, double extra_h, double* x);

#endif
