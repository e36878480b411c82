/* See lp.h. Revised simplex on the dual, the 4x4 basis refactorised at every iteration (no
 * accumulated round-off), Bland's rule; a numerical failure retries with a larger pivot
 * tolerance, then with Harris' ratio test. */
#include <math.h>
#include "lp.h"

#define NR 4
#define TOL_R 1e-10       /* reduced cost */
#define TOL_H 1e-9        /* primal feasibility relaxation of the Harris ratio test */
#define MAXIT 200

typedef struct { double a[NR][NR]; int p[NR]; } lu4;

static int lu_factor(lu4* f) {
  for (int i = 0; i < NR; ++i) f->p[i] = i;
  for (int c = 0; c < NR; ++c) {
    int q = c;
    for (int i = c + 1; i < NR; ++i) if (fabs(f->a[i][c]) > fabs(f->a[q][c])) q = i;
    if (fabs(f->a[q][c]) < 1e-13) return 0;
    if (q != c) {
      for (int j = 0; j < NR; ++j) { double s = f->a[c][j]; f->a[c][j] = f->a[q][j]; f->a[q][j] = s; }
      int s = f->p[c]; f->p[c] = f->p[q]; f->p[q] = s;
    }
    for (int i = c + 1; i < NR; ++i) {
      f->a[i][c] /= f->a[c][c];
      for (int j = c + 1; j < NR; ++j) f->a[i][j] -= f->a[i][c] * f->a[c][j];
    }
  }
  return 1;
}

static void lu_solve(const lu4* f, const double* r, double* x) {      /* A x = r */
  double y[NR];
  for (int i = 0; i < NR; ++i) {
    double s = r[f->p[i]];
    for (int j = 0; j < i; ++j) s -= f->a[i][j] * y[j];
    y[i] = s;
  }
  for (int i = NR - 1; i >= 0; --i) {
    double s = y[i];
    for (int j = i + 1; j < NR; ++j) s -= f->a[i][j] * x[j];
    x[i] = s / f->a[i][i];
  }
}

static void lu_solve_t(const lu4* f, const double* r, double* x) {    /* A' x = r */
  double y[NR];
  for (int i = 0; i < NR; ++i) {                 /* U' y = r */
    double s = r[i];
    for (int j = 0; j < i; ++j) s -= f->a[j][i] * y[j];
    y[i] = s / f->a[i][i];
  }
  double z[NR];
  for (int i = NR - 1; i >= 0; --i) {            /* L' z = y */
    double s = y[i];
    for (int j = i + 1; j < NR; ++j) s -= f->a[j][i] * z[j];
    z[i] = s;
  }
  for (int i = 0; i < NR; ++i) x[f->p[i]] = z[i];
}

/* the dual of max g'x s.t. A x >= b: max b'y s.t. A'y = -g, y >= 0, its rows signed so that the
   right-hand side rhs = sgn (-g) >= 0 */
typedef struct { int m; const double* A; double sgn[NR]; double rhs[NR]; } dual;

/* column j of [E | I]: E = sgn A' */
static void column(const dual* D, int j, double* c) {
  if (j < D->m) {
    for (int i = 0; i < NR; ++i) c[i] = D->sgn[i] * D->A[NR * j + i];
  } else {
    c[0] = c[1] = c[2] = c[3] = 0.0;
    c[j - D->m] = 1.0;
  }
}

static int factor_basis(const dual* D, const int* B, lu4* f) {
  double c[NR];
  for (int k = 0; k < NR; ++k) {
    column(D, B[k], c);
    for (int i = 0; i < NR; ++i) f->a[i][k] = c[i];
  }
  return lu_factor(f);
}

static int is_basic(const int* B, int j) {
  for (int k = 0; k < NR; ++k) if (B[k] == j) return 1;
  return 0;
}

/* max obj'z s.t. [E|I] z = (0,0,0,1), z >= 0, over columns j < ncol; 1 optimal, 0 unbounded, -1 failed */
/* pivot tolerances relative to the pivot column's largest entry, and the ratio test, per pass */
static const double PASS_TOL[3] = {1e-9, 1e-7, 1e-7};
static const int PASS_HARRIS[3] = {0, 0, 1};

static int simplex(const dual* D, int* B, const double* obj, int ncol, int pass) {
  int harris = PASS_HARRIS[pass];
  const double* g0 = D->rhs;
  for (int it = 0; it < MAXIT; ++it) {
    lu4 f;
    if (!factor_basis(D, B, &f)) return -1;
    double xb[NR], ob[NR], pi[NR], c[NR], dcol[NR];
    lu_solve(&f, g0, xb);
    for (int k = 0; k < NR; ++k) ob[k] = obj[B[k]];
    lu_solve_t(&f, ob, pi);
    int e = -1;
    for (int j = 0; j < ncol && e < 0; ++j) {
      if (is_basic(B, j)) continue;
      column(D, j, c);
      double r = obj[j] - (pi[0] * c[0] + pi[1] * c[1] + pi[2] * c[2] + pi[3] * c[3]);
      if (r > TOL_R) e = j;
    }
    if (e < 0) return 1;
    column(D, e, c);
    lu_solve(&f, c, dcol);
    double dmax = 0.0;
    for (int k = 0; k < NR; ++k) if (fabs(dcol[k]) > dmax) dmax = fabs(dcol[k]);
    double tp = PASS_TOL[pass] * (dmax > 1.0 ? dmax : 1.0);
    int l = -1;
    if (harris) {
      /* Harris: the bound theta of the relaxed ratios, then the largest pivot among the rows
         whose ratio is within it (ties: the smallest basis index) */
      double theta = 0.0;
      int any = 0;
      for (int k = 0; k < NR; ++k) {
        if (dcol[k] <= tp) continue;
        double ratio = ((xb[k] > 0.0 ? xb[k] : 0.0) + TOL_H) / dcol[k];
        if (!any || ratio < theta) theta = ratio;
        any = 1;
      }
      for (int k = 0; k < NR && any; ++k) {
        if (dcol[k] <= tp) continue;
        double ratio = (xb[k] > 0.0 ? xb[k] : 0.0) / dcol[k];
        if (ratio > theta) continue;
        if (l < 0 || dcol[k] > dcol[l] || (dcol[k] == dcol[l] && B[k] < B[l])) l = k;
      }
    } else {
      /* Bland: the smallest ratio, ties to the smallest basis index */
      double best = 0.0;
      for (int k = 0; k < NR; ++k) {
        if (dcol[k] <= tp) continue;
        double ratio = (xb[k] > 0.0 ? xb[k] : 0.0) / dcol[k];
        if (l < 0 || ratio < best || (ratio == best && B[k] < B[l])) { best = ratio; l = k; }
      }
    }
    if (l < 0) return 0;
    B[l] = e;
  }
  return -1;
}

static int lp_pass(int m, const double* A, const double* b, const double* g, double* x, int pass) {
  if (m < 4 || m > RICH_LP_MAXROWS) return RICH_LP_FAILED;
  dual D;
  D.m = m;
  D.A = A;
  for (int i = 0; i < NR; ++i) {
    D.sgn[i] = -g[i] >= 0.0 ? 1.0 : -1.0;
    D.rhs[i] = D.sgn[i] * -g[i];
  }
  int B[NR] = {m, m + 1, m + 2, m + 3};
  double obj[RICH_LP_MAXROWS + NR];
  for (int j = 0; j < m + NR; ++j) obj[j] = j < m ? 0.0 : -1.0;       /* phase 1 */
  if (simplex(&D, B, obj, m + NR, pass) != 1) return RICH_LP_FAILED;
  const double* g0 = D.rhs;
  lu4 f;
  if (!factor_basis(&D, B, &f)) return RICH_LP_FAILED;
  double xb[NR];
  lu_solve(&f, g0, xb);
  double art = 0.0;
  for (int k = 0; k < NR; ++k) if (B[k] >= m) art += fabs(xb[k]);
  if (art > 1e-9) return RICH_LP_INFEASIBLE;   /* dual infeasible: the (bounded) primal is infeasible */
  for (int k = 0; k < NR; ++k) {                /* artificials at zero level leave the basis */
    if (B[k] < m) continue;
    int e = -1;
    double best = 1e-9;
    for (int j = 0; j < m; ++j) {
      if (is_basic(B, j)) continue;
      double c[NR], dcol[NR];
      column(&D, j, c);
      lu_solve(&f, c, dcol);
      if (fabs(dcol[k]) > best) { best = fabs(dcol[k]); e = j; }
    }
    if (e < 0) return RICH_LP_FAILED;            /* rank-deficient rows */
    B[k] = e;
    if (!factor_basis(&D, B, &f)) return RICH_LP_FAILED;
  }
  for (int j = 0; j < m + NR; ++j) obj[j] = j < m ? b[j] : 0.0;        /* phase 2 */
  int st = simplex(&D, B, obj, m, pass);
  if (st == 0) return RICH_LP_INFEASIBLE;      /* dual unbounded: primal infeasible */
  if (st != 1) return RICH_LP_FAILED;
  if (!factor_basis(&D, B, &f)) return RICH_LP_FAILED;
  lu_solve(&f, g0, xb);                        /* dual feasibility of the final basis */
  double ymax = 1.0;
  for (int k = 0; k < NR; ++k) if (fabs(xb[k]) > ymax) ymax = fabs(xb[k]);
  for (int k = 0; k < NR; ++k) if (xb[k] < -1e-9 * ymax) return RICH_LP_FAILED;
  for (int k = 0; k < NR; ++k)                 /* primal: the basis' rows are active */
    for (int i = 0; i < NR; ++i) f.a[k][i] = A[NR * B[k] + i];
  double r[NR];
  for (int k = 0; k < NR; ++k) r[k] = b[B[k]];
  if (!lu_factor(&f)) return RICH_LP_FAILED;
  lu_solve(&f, r, x);
  /* check the primal solution: every row holds (round-off aside) */
  double bmax = 1.0, viol = 0.0;
  for (int j = 0; j < m; ++j) {
    if (fabs(b[j]) > bmax) bmax = fabs(b[j]);
    double v = b[j];
    for (int i = 0; i < NR; ++i) v -= A[NR * j + i] * x[i];
    if (v > viol) viol = v;
  }
  if (!(viol <= 1e-9 * bmax)) return RICH_LP_FAILED;
  return RICH_LP_OPTIMAL;
}

int rich_lp(int m, const double* A, const double* b, const double* g, double* x) {
  /* strict Bland (no cycling); a numerical failure (singular basis, a final basis that is
     not primal and dual feasible) retries with a larger pivot tolerance, then Harris' test */
  int st = RICH_LP_FAILED;
  for (int pass = 0; pass < 3 && st == RICH_LP_FAILED; ++pass) st = lp_pass(m, A, b, g, x, pass);
  return st;
}

int rich_lp4(int m, const double* M, const double* W, const double* b, double* x) {
  if (m < 4 || m > RICH_LP_MAXROWS) return RICH_LP_FAILED;
  double A[NR * RICH_LP_MAXROWS];
  for (int j = 0; j < m; ++j) {
    A[NR * j] = M[3 * j]; A[NR * j + 1] = M[3 * j + 1]; A[NR * j + 2] = M[3 * j + 2]; A[NR * j + 3] = -W[j];
  }
  static const double g[NR] = {0.0, 0.0, 0.0, 1.0};
  return rich_lp(m, A, b, g, x);
}

int rich_lp_min_force(int m, const double* M, const double* W, const double* b, double eps, double* x) {
  /* second stage: among the solutions that keep d >= d* - eps |d*| (x holds the first stage's
     optimum), the one with the least total normal force sum_i c_r,i = sum_i (M_6i . lambda - b_6i) */
  if (m + 1 > RICH_LP_MAXROWS || m % 6) return RICH_LP_FAILED;
  double A[NR * RICH_LP_MAXROWS], b2[RICH_LP_MAXROWS], g[NR] = {0.0, 0.0, 0.0, 0.0}, x2[NR];
  for (int j = 0; j < m; ++j) {
    A[NR * j] = M[3 * j]; A[NR * j + 1] = M[3 * j + 1]; A[NR * j + 2] = M[3 * j + 2]; A[NR * j + 3] = -W[j];
    b2[j] = b[j];
  }
  A[NR * m] = A[NR * m + 1] = A[NR * m + 2] = 0.0;
  A[NR * m + 3] = 1.0;
  b2[m] = x[3] - eps * fabs(x[3]);
  for (int j = 0; j < m; j += 6) { g[0] -= M[3 * j]; g[1] -= M[3 * j + 1]; g[2] -= M[3 * j + 2]; }
  int st = rich_lp(m + 1, A, b2, g, x2);
  if (st == RICH_LP_OPTIMAL) for (int i = 0; i < NR; ++i) x[i] = x2[i];
  return st;
}


/* ------------------------------------------------------------------------------ tie-break */
#define QP_TOL 1e-12      /* a row holds when its (unit-normal) residual is >= -QP_TOL */
#define QP_TINY 1e-14     /* a step direction or a dual direction entry below this is zero */

int rich_project3(int m, const double* A, const double* c, double* z) {
  if (m < 1 || m > RICH_LP_MAXROWS) return RICH_LP_FAILED;
  double n[RICH_LP_MAXROWS][3], h[RICH_LP_MAXROWS];
  int skip[RICH_LP_MAXROWS];
  for (int k = 0; k < m; ++k) {                  /* unit normals: residuals are distances */
    double a0 = A[3 * k], a1 = A[3 * k + 1], a2 = A[3 * k + 2];
    double nr = sqrt(a0 * a0 + a1 * a1 + a2 * a2);
    skip[k] = 0;
    if (!(nr > QP_TINY)) {                       /* 0 >= c: holds or never does */
      if (c[k] > QP_TOL) return RICH_LP_INFEASIBLE;
      skip[k] = 1;
      nr = 1.0;
    }
    n[k][0] = a0 / nr; n[k][1] = a1 / nr; n[k][2] = a2 / nr; h[k] = c[k] / nr;
  }
  z[0] = z[1] = z[2] = 0.0;
  int act[3], q = 0;
  double u[3];
  for (int k = 0; k < m; ++k)                   /* non-finite rows: no projection */
    if (!isfinite(n[k][0]) || !isfinite(n[k][1]) || !isfinite(n[k][2]) || !isfinite(h[k])) return RICH_LP_FAILED;
  for (int it = 0; it < RICH_QP_MAXIT; ++it) {
    int p = -1;                                  /* the most violated row (ties: the first) */
    double sp = -QP_TOL;
    for (int k = 0; k < m; ++k) {
      if (skip[k]) continue;
      int in = 0;
      for (int j = 0; j < q; ++j) in |= act[j] == k;
      if (in) continue;
      double s = n[k][0] * z[0] + n[k][1] * z[1] + n[k][2] * z[2] - h[k];
      if (s < sp) { sp = s; p = k; }
    }
    if (p < 0) return RICH_LP_OPTIMAL;
    double up = 0.0;
    for (int inner = 0;; ++inner) {
      if (inner > RICH_QP_MAXIT) return RICH_LP_FAILED;
      /* Gram-Schmidt of the active normals: n_p = sum_j r_j n_act[j] + d, d orthogonal to them */
      double Q[3][3], R[3][3], w[3], d[3] = {n[p][0], n[p][1], n[p][2]};
      for (int j = 0; j < q; ++j) {
        double v[3] = {n[act[j]][0], n[act[j]][1], n[act[j]][2]};
        for (int i = 0; i < j; ++i) {
          R[i][j] = Q[i][0] * v[0] + Q[i][1] * v[1] + Q[i][2] * v[2];
          v[0] -= R[i][j] * Q[i][0]; v[1] -= R[i][j] * Q[i][1]; v[2] -= R[i][j] * Q[i][2];
        }
        double nv = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (!(nv > QP_TINY)) return RICH_LP_FAILED;   /* dependent active rows: never added */
        R[j][j] = nv;
        Q[j][0] = v[0] / nv; Q[j][1] = v[1] / nv; Q[j][2] = v[2] / nv;
        w[j] = Q[j][0] * n[p][0] + Q[j][1] * n[p][1] + Q[j][2] * n[p][2];
        d[0] -= w[j] * Q[j][0]; d[1] -= w[j] * Q[j][1]; d[2] -= w[j] * Q[j][2];
      }
      double r[3];
      for (int j = q - 1; j >= 0; --j) {         /* R r = w */
        double s = w[j];
        for (int i = j + 1; i < q; ++i) s -= R[j][i] * r[i];
        r[j] = s / R[j][j];
      }
      double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
      double s = n[p][0] * z[0] + n[p][1] * z[1] + n[p][2] * z[2] - h[p];
      int full = q < 3 && dd > QP_TINY * QP_TINY;   /* three active rows span R^3: d = 0 */
      double t2 = full ? -s / dd : INFINITY;     /* the step that makes row p hold */
      double t1 = INFINITY;                      /* the step at which an active multiplier hits 0 */
      int l = -1;
      for (int j = 0; j < q; ++j)
        if (r[j] > QP_TINY && u[j] / r[j] < t1) { t1 = u[j] / r[j]; l = j; }
      if (!full && l < 0) return RICH_LP_INFEASIBLE;
      double t = t2 <= t1 ? t2 : t1;
      if (full) { z[0] += t * d[0]; z[1] += t * d[1]; z[2] += t * d[2]; }
      for (int j = 0; j < q; ++j) u[j] -= t * r[j];
      up += t;
      if (full && t2 <= t1) {                    /* row p joins the active set */
        act[q] = p; u[q] = up; ++q;
        break;
      }
      for (int j = l; j < q - 1; ++j) { act[j] = act[j + 1]; u[j] = u[j + 1]; }   /* drop row l */
      --q;
    }
  }
  return RICH_LP_FAILED;
}

double rich_lp_margin(int m, const double* M, const double* W, const double* b, const double* x) {
  double dmin = INFINITY;
  for (int j = 0; j < m; ++j) {
    if (!(W[j] > 0.0)) continue;
    double v = (M[3 * j] * x[0] + M[3 * j + 1] * x[1] + M[3 * j + 2] * x[2] - b[j]) / W[j];
    if (v < dmin) dmin = v;
  }
  return dmin;
}

int rich_lp_tie_break(int m, const double* M, const double* W, const double* b, double d_floor,
                      const double* extra_g, double extra_h, double* x) {
  int n = m + (extra_g != 0);
  if (n > RICH_LP_MAXROWS) return RICH_LP_FAILED;
  double A[3 * RICH_LP_MAXROWS], c[RICH_LP_MAXROWS], z[3];
  for (int j = 0; j < m; ++j) {
    A[3 * j] = M[3 * j]; A[3 * j + 1] = M[3 * j + 1]; A[3 * j + 2] = M[3 * j + 2];
    c[j] = b[j] + W[j] * d_floor;
  }
  if (extra_g) {                                 /* extra_g . lambda <= extra_h */
    A[3 * m] = -extra_g[0]; A[3 * m + 1] = -extra_g[1]; A[3 * m + 2] = -extra_g[2];
    c[m] = -extra_h;
  }
  int st = rich_project3(n, A, c, z);
  if (st != RICH_LP_OPTIMAL) return st;
  /* check: every row holds (round-off aside) */
  double cmax = 1.0, viol = 0.0;
  for (int j = 0; j < n; ++j) {
    if (fabs(c[j]) > cmax) cmax = fabs(c[j]);
    double v = c[j] - (A[3 * j] * z[0] + A[3 * j + 1] * z[1] + A[3 * j + 2] * z[2]);
    if (v > viol) viol = v;
  }
  if (!(viol <= 1e-9 * cmax)) return RICH_LP_FAILED;
  x[0] = z[0]; x[1] = z[1]; x[2] = z[2];
  x[3] = rich_lp_margin(m, M, W, b, x);
  return RICH_LP_OPTIMAL;
}
