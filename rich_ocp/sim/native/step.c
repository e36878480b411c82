/* One control step of the writing simulation, native: the generic stepping glue.
 *
 * An actuation (object mode, hand mode, OCP replay) is three CasADi functions generated into
 * the same library as this file (rich_ocp/sim/actuation.py builds them):
 *
 *   rich_lp_rows(qpos, qvel, qfrc_bias, sensordata, state, ref, par) -> (rows, aux)
 *       the per-step force LP's rows: M (NROW x RICH_LP_NLAM, row-major) then b (NROW)  [RICH_HAS_LP]
 *   rich_command(qpos, qvel, qfrc_bias, sensordata, state, ref, par, aux, lp[RICH_LP_NX], code[1])
 *       -> (ctrl[nu], xfrc[6], state', row[ncol])
 *   rich_post(state, acc, row) -> (state', row')                                [RICH_HAS_POST]
 *
 * (the layouts of rows and lp: rich_ocp/sim/schema.py LP_ROWS, LP_SOLUTION; their sizes are
 * lp.h's RICH_LP_NLAM, RICH_LP_NX, RICH_LP_D, which a test checks against them)
 *
 * rich_step(ctx, k): lp_rows, the LP (lp.c, with the fallback weights when the LP with the
 * paper's weights is infeasible), command; the controls go to mjData (d->ctrl of the listed
 * actuators, d->xfrc_applied of the pen body), the row to the log; then n_sub mj_step calls,
 * summing the listed sensordata entries over them into acc; then post. Returns a bit set:
 * 1 = a MuJoCo instability warning was raised during the step, 2 = non-finite qpos/qvel,
 * 4 = k outside the log.
 * rich_replay_physics(ctx, k) applies recorded controls of step k and steps the physics only
 * (the physics-only baseline of benchmarks/sim_modes.py).
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <mujoco/mujoco.h>
#include "lp.h"

typedef long long int casadi_int;
#define CASADI_FN(name)                                                                          \
  int name(const double** arg, double** res, casadi_int* iw, double* w, int mem);                \
  int name##_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);

#if RICH_HAS_LP
CASADI_FN(rich_lp_rows)
#endif
CASADI_FN(rich_command)
#if RICH_HAS_POST
CASADI_FN(rich_post)
#endif

typedef struct {
  /* set by Python (rich_ocp/sim/actuation.py NativeStepper) */
  mjModel* m;
  mjData* d;
  int n_sub;           /* physics steps per control step */
  int pen_body;        /* body whose xfrc_applied the command sets (-1: none) */
  int nu;              /* controls the command writes into d->ctrl[act[i]] */
  const int* act;
  int n_state;
  double* state;
  const double* par;
  const double* ref;   /* reference table, row k - k0, n_ref columns */
  int n_ref;
  int k0;
  double* log;         /* log, row k - k0 (every step, settling included), n_col columns */
  int n_col;
  int n_log_rows;
  int n_acc;
  const int* acc_idx;  /* sensordata entries summed over the physics steps */
  double* acc;
  int nrow;            /* LP rows */
  const double* W;     /* LP weights and fallback weights (nrow each) */
  const double* W_fb;
  int n_aux;
  double* rec;         /* if not NULL: per step k - k0 the applied controls (nu) and xfrc (6) */
  int n_rec_rows;
  int col_ctrl_us;     /* log columns of the step's timing [us, wall]: controller, command, physics */
  int col_cmd_us;
  int col_phys_us;
  int force_objective; /* 0: the margin LP; 1: then the least total normal force (rich_lp_min_force) */
  double min_force_eps;
  int tie_break;       /* 1: the least-norm solution among those within tie_delta of the optimum */
  double tie_delta;
  /* owned by C (rich_init / rich_free) */
  const double** arg;
  double** res;
  casadi_int* iw;
  double* w;
  double* rows;
  double* aux;
  double* state_new;
  double* ctrl;
  double* xfrc;
  double* row_new;
} rich_ctx;

static void grow(casadi_int* a, casadi_int* r, casadi_int* i, casadi_int* w,
                 casadi_int a2, casadi_int r2, casadi_int i2, casadi_int w2) {
  if (a2 > *a) *a = a2;
  if (r2 > *r) *r = r2;
  if (i2 > *i) *i = i2;
  if (w2 > *w) *w = w2;
}

int rich_init(rich_ctx* c) {
  casadi_int na = 0, nr = 0, ni = 0, nw = 0, a, r, i, w;
#if RICH_HAS_LP
  rich_lp_rows_work(&a, &r, &i, &w);
  grow(&na, &nr, &ni, &nw, a, r, i, w);
#endif
  rich_command_work(&a, &r, &i, &w);
  grow(&na, &nr, &ni, &nw, a, r, i, w);
#if RICH_HAS_POST
  rich_post_work(&a, &r, &i, &w);
  grow(&na, &nr, &ni, &nw, a, r, i, w);
#endif
  c->arg = (const double**)calloc((size_t)na + 1, sizeof(double*));
  c->res = (double**)calloc((size_t)nr + 1, sizeof(double*));
  c->iw = (casadi_int*)calloc((size_t)ni + 1, sizeof(casadi_int));
  c->w = (double*)calloc((size_t)nw + 1, sizeof(double));
  c->rows = (double*)calloc((RICH_LP_NLAM + 1) * (size_t)c->nrow + 1, sizeof(double));
  c->aux = (double*)calloc((size_t)c->n_aux + 1, sizeof(double));
  c->state_new = (double*)calloc((size_t)c->n_state + 1, sizeof(double));
  c->ctrl = (double*)calloc((size_t)c->nu + 1, sizeof(double));
  c->xfrc = (double*)calloc(6, sizeof(double));
  c->row_new = (double*)calloc((size_t)c->n_col + 1, sizeof(double));
  if (!c->arg || !c->res || !c->iw || !c->w || !c->rows || !c->aux || !c->state_new || !c->ctrl ||
      !c->xfrc || !c->row_new) return 0;
  return 1;
}

void rich_free(rich_ctx* c) {
  free((void*)c->arg); free(c->res); free(c->iw); free(c->w); free(c->rows); free(c->aux);
  free(c->state_new); free(c->ctrl); free(c->xfrc); free(c->row_new);
  c->arg = NULL;
}

/* the LP with the paper's weights (and, with force_objective 1, its least-force second stage),
   else with the fallback weights; code 0 optimal (d >= 0), 1 relaxed (d < 0), 2 fallback,
   3 failed (x = 0, d = NaN), 4 the tie-break failed (the LP's own vertex kept). With tie_break,
   the solution is the least-norm one among those within tie_delta of the last stage's optimum
   (lp.h, rich_lp_tie_break), and x[RICH_LP_D] its margin. */
static int force_lp(rich_ctx* c, const double* rows, double* x) {
  const double* M = rows;
  const double* b = rows + RICH_LP_NLAM * c->nrow;
  int st = rich_lp4(c->nrow, M, c->W, b, x);
  if (st == RICH_LP_OPTIMAL) {
    int code = x[RICH_LP_D] >= 0.0 ? 0 : 1;
    double d_star = x[RICH_LP_D];
    int tb = RICH_LP_OPTIMAL;
    if (c->force_objective == 1 &&
        rich_lp_min_force(c->nrow, M, c->W, b, c->min_force_eps, x) == RICH_LP_OPTIMAL) {
      if (c->tie_break) {
        double g[RICH_LP_NLAM] = {0.0};          /* the total normal force's gradient in lambda */
        for (int j = 0; j < c->nrow; j += 6) for (int l = 0; l < RICH_LP_NLAM; ++l) g[l] += M[RICH_LP_NLAM * j + l];
        double h = g[0] * x[0] + g[1] * x[1] + g[2] * x[2] + c->tie_delta;
        tb = rich_lp_tie_break(c->nrow, M, c->W, b, d_star - c->min_force_eps * fabs(d_star), g, h, x);
      }
    } else if (c->tie_break) {
      tb = rich_lp_tie_break(c->nrow, M, c->W, b, d_star - c->tie_delta, 0, 0.0, x);
    }
    return tb == RICH_LP_OPTIMAL ? code : 4;
  }
  st = rich_lp4(c->nrow, M, c->W_fb, b, x);
  if (st == RICH_LP_OPTIMAL) {
    if (c->tie_break && rich_lp_tie_break(c->nrow, M, c->W_fb, b, x[RICH_LP_D] - c->tie_delta, 0, 0.0, x) != RICH_LP_OPTIMAL)
      return 4;
    return 2;
  }
  for (int l = 0; l < RICH_LP_NLAM; ++l) x[l] = 0.0;
  x[RICH_LP_D] = NAN;
  return 3;
}

static double now_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

static int physics(rich_ctx* c) {
  mjModel* m = c->m;
  mjData* d = c->d;
  for (int a = 0; a < c->n_acc; ++a) c->acc[a] = 0.0;
  int warn0 = d->warning[mjWARN_BADQACC].number + d->warning[mjWARN_BADQPOS].number +
              d->warning[mjWARN_BADQVEL].number + d->warning[mjWARN_CONTACTFULL].number +
              d->warning[mjWARN_CNSTRFULL].number;
  for (int s = 0; s < c->n_sub; ++s) {
    mj_step(m, d);
    for (int a = 0; a < c->n_acc; ++a) c->acc[a] += d->sensordata[c->acc_idx[a]];
  }
  int warn1 = d->warning[mjWARN_BADQACC].number + d->warning[mjWARN_BADQPOS].number +
              d->warning[mjWARN_BADQVEL].number + d->warning[mjWARN_CONTACTFULL].number +
              d->warning[mjWARN_CNSTRFULL].number;
  int flags = warn1 != warn0 ? 1 : 0;
  for (int i = 0; i < m->nq; ++i) if (!isfinite(d->qpos[i])) { flags |= 2; break; }
  for (int i = 0; i < m->nv && !(flags & 2); ++i) if (!isfinite(d->qvel[i])) { flags |= 2; break; }
  return flags;
}

int rich_step(rich_ctx* c, int k) {
  mjData* d = c->d;
  const double* ref = c->ref + (size_t)(k - c->k0) * c->n_ref;
  if (k - c->k0 < 0 || k - c->k0 >= c->n_log_rows) return 4;
  double* row = c->log + (size_t)(k - c->k0) * c->n_col;
  double x[RICH_LP_NX] = {0.0};
  double code = 0.0;
  double t0 = now_us();
#if RICH_HAS_LP
  c->arg[0] = d->qpos; c->arg[1] = d->qvel; c->arg[2] = d->qfrc_bias; c->arg[3] = d->sensordata;
  c->arg[4] = c->state; c->arg[5] = ref; c->arg[6] = c->par;
  c->res[0] = c->rows; c->res[1] = c->aux;
  rich_lp_rows(c->arg, c->res, c->iw, c->w, 0);
  code = (double)force_lp(c, c->rows, x);
#endif
  double t1 = now_us();
  c->arg[0] = d->qpos; c->arg[1] = d->qvel; c->arg[2] = d->qfrc_bias; c->arg[3] = d->sensordata;
  c->arg[4] = c->state; c->arg[5] = ref; c->arg[6] = c->par; c->arg[7] = c->aux;
  c->arg[8] = x; c->arg[9] = &code;
  c->res[0] = c->ctrl; c->res[1] = c->xfrc; c->res[2] = c->state_new; c->res[3] = row;
  rich_command(c->arg, c->res, c->iw, c->w, 0);
  memcpy(c->state, c->state_new, sizeof(double) * (size_t)c->n_state);
  for (int i = 0; i < c->nu; ++i) d->ctrl[c->act[i]] = c->ctrl[i];
  if (c->pen_body >= 0) memcpy(d->xfrc_applied + 6 * c->pen_body, c->xfrc, 6 * sizeof(double));
  if (c->rec && k - c->k0 < c->n_rec_rows) {     /* k - k0 >= 0 here */
    double* r = c->rec + (size_t)(k - c->k0) * (c->nu + 6);
    memcpy(r, c->ctrl, sizeof(double) * (size_t)c->nu);
    memcpy(r + c->nu, c->xfrc, 6 * sizeof(double));
  }
  double t2 = now_us();
  int flags = physics(c);
  double t3 = now_us();
#if RICH_HAS_POST
  c->arg[0] = c->state; c->arg[1] = c->acc; c->arg[2] = row;
  c->res[0] = c->state_new; c->res[1] = c->row_new;
  rich_post(c->arg, c->res, c->iw, c->w, 0);
  memcpy(c->state, c->state_new, sizeof(double) * (size_t)c->n_state);
  memcpy(row, c->row_new, sizeof(double) * (size_t)c->n_col);
#endif
  row[c->col_ctrl_us] = t1 - t0;
  row[c->col_cmd_us] = t2 - t0;
  row[c->col_phys_us] = t3 - t2;
  return flags;
}

int rich_replay_physics(rich_ctx* c, int k) {
  mjData* d = c->d;
  if (k - c->k0 < 0 || k - c->k0 >= c->n_rec_rows) return 4;
  const double* r = c->rec + (size_t)(k - c->k0) * (c->nu + 6);
  for (int i = 0; i < c->nu; ++i) d->ctrl[c->act[i]] = r[i];
  if (c->pen_body >= 0) memcpy(d->xfrc_applied + 6 * c->pen_body, r + c->nu, 6 * sizeof(double));
  return physics(c);
}

/* the controller alone (lp_rows + LP) on the current mjData, for timing; returns the LP code */
int rich_controller(rich_ctx* c, int k, double* x) {
#if RICH_HAS_LP
  mjData* d = c->d;
  const double* ref = c->ref + (size_t)(k - c->k0) * c->n_ref;
  c->arg[0] = d->qpos; c->arg[1] = d->qvel; c->arg[2] = d->qfrc_bias; c->arg[3] = d->sensordata;
  c->arg[4] = c->state; c->arg[5] = ref; c->arg[6] = c->par;
  c->res[0] = c->rows; c->res[1] = c->aux;
  rich_lp_rows(c->arg, c->res, c->iw, c->w, 0);
  return force_lp(c, c->rows, x);
#else
  (void)c; (void)k; (void)x;
  return -1;
#endif
}

double rich_lp_solve(int m, const double* M, const double* W, const double* b, double* x) {
  return (double)rich_lp4(m, M, W, b, x);
}
