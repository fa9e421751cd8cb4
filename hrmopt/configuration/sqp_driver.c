/* The SQP of hrmopt.configuration.sqp in C: the same iteration as DenseSqp._solve_python, with the
 * QP solved by a dense dual active-set method (Goldfarb and Idnani, 1983) instead of DAQP.
 *
 * This file is appended to the C that CasADi generates for the SQP's two functions; the Python
 * side defines, before it:
 *   SQP_N, SQP_NP, SQP_NG, SQP_NEQ      sizes (variables, parameters, rows, leading equality rows)
 *   SQP_EVAL, SQP_MERIT                 the generated functions (x, p, lam) -> (f, grad f, g, J, H)
 *                                       and (x, p) -> (f, g), dense, column-major
 *   SQP_DRIVER                          the name of the exported driver (CasADi's external API)
 *
 * Driver inputs: x0 (n), p (np), lbx, ubx (n), lbg, ubg (ng), lam0 (ng), settings (8: max_iter,
 * step_tol, viol_tol, delta_init, curvature_floor, armijo, min_step, qp_feas_tol).
 * Outputs: x (n), lam (ng), info (3: converged, iterations, status: 0 converged, 1 iteration limit,
 * 2 QP not solved, 3 line search failed).
 */
#include <math.h>
#include <string.h>

#define SQP_NC (2 * (SQP_NG + SQP_N))  /* one-sided inequality constraints of a QP, at most */
#define SQP_KMAX (SQP_N)                /* linearly independent active constraints, at most */

/* ------------------------------------------------------------------ dense linear algebra */
/* Column-major n x n. Cholesky in place (lower); 0 on success. */
static int sqp_chol(int n, casadi_real* a) {
  for (int j = 0; j < n; ++j) {
    casadi_real s = a[j + j * n];
    for (int k = 0; k < j; ++k) s -= a[j + k * n] * a[j + k * n];
    if (!(s > 0)) return 1;
    casadi_real d = sqrt(s);
    a[j + j * n] = d;
    for (int i = j + 1; i < n; ++i) {
      casadi_real t = a[i + j * n];
      for (int k = 0; k < j; ++k) t -= a[i + k * n] * a[j + k * n];
      a[i + j * n] = t / d;
    }
  }
  return 0;
}

/* Solve L L' x = b in place. */
static void sqp_chol_solve(int n, const casadi_real* l, casadi_real* b) {
  for (int i = 0; i < n; ++i) {
    casadi_real s = b[i];
    for (int k = 0; k < i; ++k) s -= l[i + k * n] * b[k];
    b[i] = s / l[i + i * n];
  }
  for (int i = n - 1; i >= 0; --i) {
    casadi_real s = b[i];
    for (int k = i + 1; k < n; ++k) s -= l[k + i * n] * b[k];
    b[i] = s / l[i + i * n];
  }
}

/* Rotate the plane (p, q) of the symmetric a by the Jacobi rotation that zeroes a[p, q]; v = v R. */
static void sqp_rotate(int n, casadi_real* a, casadi_real* v, int p, int q) {
  casadi_real apq = a[p + q * n], app = a[p + p * n], aqq = a[q + q * n];
  casadi_real theta = (aqq - app) / (2 * apq);
  casadi_real t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1));
  casadi_real c = 1 / sqrt(t * t + 1), s = t * c;
  for (int k = 0; k < n; ++k) { /* columns p, q of a R; the rows of R' a R are their transposes */
    casadi_real akp = a[k + p * n], akq = a[k + q * n];
    a[k + p * n] = c * akp - s * akq;
    a[k + q * n] = s * akp + c * akq;
  }
  for (int k = 0; k < n; ++k) {
    a[p + k * n] = a[k + p * n];
    a[q + k * n] = a[k + q * n];
  }
  a[p + p * n] = app - t * apq; /* the (p, q) block of R' a R */
  a[q + q * n] = aqq + t * apq;
  a[p + q * n] = a[q + p * n] = 0;
  for (int k = 0; k < n; ++k) {
    casadi_real vkp = v[k + p * n], vkq = v[k + q * n];
    v[k + p * n] = c * vkp - s * vkq;
    v[k + q * n] = s * vkp + c * vkq;
  }
}

/* Eigenvalues ev and eigenvectors (columns of v) of the symmetric a (destroyed): cyclic Jacobi.
 * v holds an orthogonal start on entry (the identity, or the eigenvectors of a nearby matrix:
 * the SQP's Hessians change little between iterations); a is first rotated into that basis,
 * where it is nearly diagonal and few rotations remain. */
static void sqp_eig(int n, casadi_real* a, casadi_real* v, casadi_real* ev) {
  casadi_real t[SQP_N * SQP_N];
  for (int j = 0; j < n; ++j) /* t = a v */
    for (int i = 0; i < n; ++i) {
      casadi_real sum = 0;
      for (int k = 0; k < n; ++k) sum += a[i + k * n] * v[k + j * n];
      t[i + j * n] = sum;
    }
  for (int j = 0; j < n; ++j) /* a = v' t */
    for (int i = 0; i <= j; ++i) {
      casadi_real sum = 0;
      for (int k = 0; k < n; ++k) sum += v[k + i * n] * t[k + j * n];
      a[i + j * n] = a[j + i * n] = sum;
    }
  casadi_real total = 0;
  for (int i = 0; i < n * n; ++i) total += a[i] * a[i];
  for (int sweep = 0; sweep < 60; ++sweep) {
    casadi_real off = 0;
    for (int q = 1; q < n; ++q)
      for (int p = 0; p < q; ++p) off += a[p + q * n] * a[p + q * n];
    if (off <= 1e-28 * total) break;
    for (int q = 1; q < n; ++q)
      for (int p = 0; p < q; ++p) { /* rotations that cannot change a diagonal entry by 1e-15 relative are skipped */
        casadi_real apq = a[p + q * n];
        if (apq * apq > 1e-30 * total) sqp_rotate(n, a, v, p, q);
      }
  }
  for (int i = 0; i < n; ++i) ev[i] = a[i + i * n];
}

/* ------------------------------------------------------------------ the QP */
/* min 1/2 d' G d + c' d  s.t.  rows i < SQP_NEQ: J_i d = lo_i;  lo_i <= J_i d <= hi_i;  lb <= d <= ub.
 * Constraint k (one-sided, "n_k' d <= b_k"): k < 2 NG: row k / 2, upper if k even, lower if odd;
 * else variable (k - 2 NG) / 2, likewise. Rows are scaled to unit norm. */
typedef struct {
  casadi_real l[SQP_N * SQP_N];        /* Cholesky factor of G */
  casadi_real nrm[SQP_N * SQP_KMAX];   /* active normals (columns) */
  casadi_real w[SQP_N * SQP_KMAX];     /* G^-1 N */
  casadi_real m[SQP_KMAX * SQP_KMAX];  /* N' G^-1 N, then its factor */
  casadi_real u[SQP_KMAX];             /* active multipliers (scaled rows) */
  int act[SQP_KMAX];                   /* active constraint ids (equalities: -1 - row) */
  int k;                               /* number active */
  casadi_real scale[SQP_NG];           /* 1 / |J_i| */
} sqp_qp_t;

static void sqp_normal(const casadi_real* jac, const sqp_qp_t* s, int id, casadi_real* out) {
  int row = id < 0 ? -1 - id : (id < 2 * SQP_NG ? id / 2 : -1);
  casadi_real sign = (id >= 0 && (id & 1)) ? -1.0 : 1.0;
  if (row >= 0) {
    for (int j = 0; j < SQP_N; ++j) out[j] = sign * jac[row + j * SQP_NG] * s->scale[row];
  } else {
    for (int j = 0; j < SQP_N; ++j) out[j] = 0;
    out[(id - 2 * SQP_NG) / 2] = sign;
  }
}

static casadi_real sqp_rhs(const sqp_qp_t* s, int id, const casadi_real* lo, const casadi_real* hi,
                           const casadi_real* lb, const casadi_real* ub) {
  if (id < 0) return lo[-1 - id] * s->scale[-1 - id];
  if (id < 2 * SQP_NG) return (id & 1) ? -lo[id / 2] * s->scale[id / 2] : hi[id / 2] * s->scale[id / 2];
  int j = (id - 2 * SQP_NG) / 2;
  return (id & 1) ? -lb[j] : ub[j];
}

/* W = G^-1 N and the factor of M = N' W for the current active set; 0 on success. */
static int sqp_refactor(sqp_qp_t* s) {
  int n = SQP_N, k = s->k;
  for (int c = 0; c < k; ++c) {
    memcpy(s->w + c * n, s->nrm + c * n, n * sizeof(casadi_real));
    sqp_chol_solve(n, s->l, s->w + c * n);
  }
  for (int a = 0; a < k; ++a)
    for (int b = 0; b < k; ++b) {
      casadi_real t = 0;
      for (int j = 0; j < n; ++j) t += s->nrm[j + a * n] * s->w[j + b * n];
      s->m[a + b * k] = t;
    }
  return k ? sqp_chol(k, s->m) : 0;
}

/* Solve the QP; d (n) and the row multipliers lam (NG, CasADi's sign: > 0 at an upper bound).
 * Returns 0 at the optimum; else 1 (G not positive definite), 2 (dependent equality rows), 3 (infeasible),
 * 4 or 5 (the active set degenerate), 6 (step limit). */
static int sqp_qp(sqp_qp_t* s, const casadi_real* g, const casadi_real* c, const casadi_real* jac,
                  const casadi_real* lo, const casadi_real* hi, const casadi_real* lb, const casadi_real* ub,
                  casadi_real* d, casadi_real* lam) {
  const int n = SQP_N;
  casadi_real np_[SQP_N], v[SQP_N], z[SQP_N], r[SQP_KMAX];
  memcpy(s->l, g, n * n * sizeof(casadi_real));
  if (sqp_chol(n, s->l)) return 1;
  for (int i = 0; i < SQP_NG; ++i) {
    casadi_real t = 0;
    for (int j = 0; j < n; ++j) t += jac[i + j * SQP_NG] * jac[i + j * SQP_NG];
    s->scale[i] = t > 0 ? 1 / sqrt(t) : 0;
  }
  for (int j = 0; j < n; ++j) d[j] = -c[j];
  sqp_chol_solve(n, s->l, d); /* unconstrained minimum */
  s->k = 0;
  int optimal = 0;
  for (int step = 0; step < 10 * (SQP_NC + SQP_NEQ) && !optimal; ++step) {
    /* the constraint to add: the next equality, else the most violated inequality */
    int p = 0, is_eq = 0;
    casadi_real worst = 1e-12;
    int have = 0;
    for (int e = 0; e < SQP_NEQ && !have; ++e) {
      int id = -1 - e, found = 0;
      for (int a = 0; a < s->k; ++a) found |= s->act[a] == id;
      if (!found) { p = id; is_eq = 1; have = 1; }
    }
    if (!have) {
      for (int id = 2 * SQP_NEQ; id < SQP_NC; ++id) {
        casadi_real b = sqp_rhs(s, id, lo, hi, lb, ub);
        if (!isfinite(b)) continue;
        int found = 0;
        for (int a = 0; a < s->k; ++a) found |= s->act[a] == id;
        if (found) continue;
        sqp_normal(jac, s, id, np_);
        casadi_real val = -b;
        for (int j = 0; j < n; ++j) val += np_[j] * d[j];
        if (val > worst) { worst = val; p = id; have = 1; }
      }
      if (!have) { optimal = 1; break; } /* no violated constraint left */
    }
    sqp_normal(jac, s, p, np_);
    casadi_real up = 0; /* multiplier of p */
    for (int inner = 0; inner <= SQP_KMAX + 1; ++inner) {
      memcpy(v, np_, n * sizeof(casadi_real));
      sqp_chol_solve(n, s->l, v);
      for (int a = 0; a < s->k; ++a) {
        casadi_real t = 0;
        for (int j = 0; j < n; ++j) t += s->nrm[j + a * n] * v[j];
        r[a] = t;
      }
      /* r = M^-1 N' v */
      int k = s->k;
      for (int a = 0; a < k; ++a) { /* forward with the factor of M */
        casadi_real t = r[a];
        for (int b = 0; b < a; ++b) t -= s->m[a + b * k] * r[b];
        r[a] = t / s->m[a + a * k];
      }
      for (int a = k - 1; a >= 0; --a) {
        casadi_real t = r[a];
        for (int b = a + 1; b < k; ++b) t -= s->m[b + a * k] * r[b];
        r[a] = t / s->m[a + a * k];
      }
      casadi_real zn = 0, nn = 0, viol = -sqp_rhs(s, p, lo, hi, lb, ub);
      for (int j = 0; j < n; ++j) {
        casadi_real t = v[j];
        for (int a = 0; a < k; ++a) t -= s->w[j + a * n] * r[a];
        z[j] = -t;
        zn += np_[j] * t;
        nn += np_[j] * v[j];
        viol += np_[j] * d[j];
      }
      casadi_real t2 = zn > 1e-12 * nn ? viol / zn : INFINITY; /* full step (signed for an equality) */
      if (is_eq && !isfinite(t2)) return 2; /* dependent equality rows */
      casadi_real t1 = INFINITY;
      int block = -1;
      casadi_real dir = (is_eq && t2 < 0) ? -1.0 : 1.0; /* an equality's multiplier may decrease */
      for (int a = 0; a < k; ++a) {
        if (s->act[a] < 0) continue; /* equality multipliers are free */
        casadi_real ra = dir * r[a];
        if (ra > 1e-14 && s->u[a] / ra < t1) { t1 = s->u[a] / ra; block = a; }
      }
      casadi_real t = fmin(t1, fabs(t2));
      if (!isfinite(t)) return 3; /* infeasible */
      if (isfinite(t2)) for (int j = 0; j < n; ++j) d[j] += dir * t * z[j];
      for (int a = 0; a < k; ++a) s->u[a] -= dir * t * r[a];
      up += dir * t;
      if (isfinite(t2) && fabs(t2) <= t1) { /* p becomes active */
        if (s->k >= SQP_KMAX) return 4;
        memcpy(s->nrm + s->k * n, np_, n * sizeof(casadi_real));
        s->act[s->k] = p;
        s->u[s->k] = up;
        s->k++;
        if (sqp_refactor(s)) return 5;
        break;
      }
      /* drop the blocking constraint and go on with p */
      for (int a = block; a + 1 < s->k; ++a) {
        memcpy(s->nrm + a * n, s->nrm + (a + 1) * n, n * sizeof(casadi_real));
        s->act[a] = s->act[a + 1];
        s->u[a] = s->u[a + 1];
      }
      s->k--;
      if (sqp_refactor(s)) return 5;
    }
  }
  if (!optimal) return 6;
  for (int i = 0; i < SQP_NG; ++i) lam[i] = 0;
  for (int a = 0; a < s->k; ++a) {
    int id = s->act[a];
    if (id < 0) lam[-1 - id] += s->u[a] * s->scale[-1 - id];
    else if (id < 2 * SQP_NG) lam[id / 2] += ((id & 1) ? -1.0 : 1.0) * s->u[a] * s->scale[id / 2];
  }
  return 0;
}

/* ------------------------------------------------------------------ the SQP */
static casadi_real sqp_violation(const casadi_real* g, const casadi_real* lbg, const casadi_real* ubg,
                                 casadi_real* viol) {
  casadi_real worst = 0;
  for (int i = 0; i < SQP_NG; ++i) {
    casadi_real v = fmax(0.0, fmax(lbg[i] - g[i], g[i] - ubg[i]));
    viol[i] = v;
    worst = fmax(worst, v);
  }
  return worst;
}

static void sqp_clip(const casadi_real* x, const casadi_real* lbx, const casadi_real* ubx, casadi_real* out) {
  for (int j = 0; j < SQP_N; ++j) out[j] = fmin(fmax(x[j], lbx[j]), ubx[j]);
}

#define SQP_CAT2(a, b) a##b
#define SQP_CAT(a, b) SQP_CAT2(a, b)

CASADI_SYMBOL_EXPORT casadi_int SQP_CAT(SQP_DRIVER, _n_in)(void) { return 8; }
CASADI_SYMBOL_EXPORT casadi_int SQP_CAT(SQP_DRIVER, _n_out)(void) { return 3; }
CASADI_SYMBOL_EXPORT const casadi_int* SQP_CAT(SQP_DRIVER, _sparsity_in)(casadi_int i) {
  static const casadi_int sizes[8] = {SQP_N, SQP_NP, SQP_N, SQP_N, SQP_NG, SQP_NG, SQP_NG, 8};
  static casadi_int pattern[8][4 + SQP_NG + SQP_N + SQP_NP + 8];
  if (i < 0 || i >= 8) return 0;
  pattern[i][0] = sizes[i]; pattern[i][1] = 1; pattern[i][2] = 0; pattern[i][3] = sizes[i];
  for (int k = 0; k < sizes[i]; ++k) pattern[i][4 + k] = k;
  return pattern[i];
}
CASADI_SYMBOL_EXPORT const casadi_int* SQP_CAT(SQP_DRIVER, _sparsity_out)(casadi_int i) {
  static const casadi_int sizes[3] = {SQP_N, SQP_NG, 3};
  static casadi_int pattern[3][4 + SQP_NG + SQP_N + 3];
  if (i < 0 || i >= 3) return 0;
  pattern[i][0] = sizes[i]; pattern[i][1] = 1; pattern[i][2] = 0; pattern[i][3] = sizes[i];
  for (int k = 0; k < sizes[i]; ++k) pattern[i][4 + k] = k;
  return pattern[i];
}

CASADI_SYMBOL_EXPORT int SQP_DRIVER(const casadi_real** arg, casadi_real** res, casadi_int* iw_unused,
                                    casadi_real* w_unused, int mem) {
  enum { N = SQP_N, NG = SQP_NG };
  const casadi_real *x0 = arg[0], *p = arg[1], *lbx = arg[2], *ubx = arg[3], *lbg = arg[4], *ubg = arg[5],
                    *lam0 = arg[6], *set = arg[7];
  const int max_iter = (int)set[0];
  const casadi_real step_tol = set[1], viol_tol = set[2], delta_init = set[3], floor_ = set[4], armijo = set[5],
                    min_step = set[6], qp_feas_tol = set[7];
  casadi_real x[N], xt[N], d[N], lbd[N], ubd[N], gf[N], ev[N], lam[NG], lam_qp[NG], mu[NG], viol[NG],
      viol_t[NG], lba[NG], uba[NG], g[NG], gt[NG], jac[NG * N], hess[N * N], b[N * N], v[N * N], f, ft;
  const casadi_real* a[SQP_SZ_ARG + 1];
  casadi_real* r[SQP_SZ_RES + 1];
  casadi_int iw[SQP_SZ_IW + 1];
  casadi_real w[SQP_SZ_W + 1];
  sqp_qp_t qp;
  int status = 1, it = 0, converged = 0;
  (void)iw_unused; (void)w_unused; (void)mem;
  sqp_clip(x0, lbx, ubx, x);
  memcpy(lam, lam0, NG * sizeof(casadi_real));
  for (int i = 0; i < N * N; ++i) v[i] = (i % (N + 1)) == 0; /* eigenvectors: identity, then the last ones */
  for (int i = 0; i < NG; ++i) mu[i] = 0;
  casadi_real delta = delta_init;
  for (it = 1; it <= max_iter; ++it) {
    a[0] = x; a[1] = p; a[2] = lam;
    r[0] = &f; r[1] = gf; r[2] = g; r[3] = jac; r[4] = hess;
    if (SQP_EVAL(a, r, iw, w, 0)) { status = 2; break; }
    casadi_real worst_viol = sqp_violation(g, lbg, ubg, viol);
    for (int i = 0; i < N; ++i)
      for (int j = 0; j < N; ++j) b[i + j * N] = 0.5 * (hess[i + j * N] + hess[j + i * N]);
    sqp_eig(N, b, v, ev);
    for (int i = 0; i < N; ++i) ev[i] = fmax(ev[i] + delta, floor_);
    for (int i = 0; i < N; ++i) /* B = V diag(ev) V' (convexified Lagrangian Hessian) */
      for (int j = 0; j <= i; ++j) {
        casadi_real t = 0;
        for (int k = 0; k < N; ++k) t += v[i + k * N] * ev[k] * v[j + k * N];
        b[i + j * N] = b[j + i * N] = t;
      }
    for (int i = 0; i < NG; ++i) { lba[i] = lbg[i] - g[i]; uba[i] = ubg[i] - g[i]; }
    for (int j = 0; j < N; ++j) { lbd[j] = lbx[j] - x[j]; ubd[j] = ubx[j] - x[j]; }
    if (sqp_qp(&qp, b, gf, jac, lba, uba, lbd, ubd, d, lam_qp)) { status = 2; break; }
    casadi_real qp_worst = 0, dmax = 0;
    for (int i = 0; i < NG; ++i) {
      casadi_real t = 0;
      for (int j = 0; j < N; ++j) t += jac[i + j * NG] * d[j];
      qp_worst = fmax(qp_worst, fmax(lba[i] - t, t - uba[i]));
    }
    for (int j = 0; j < N; ++j) {
      qp_worst = fmax(qp_worst, fmax(lbd[j] - d[j], d[j] - ubd[j]));
      dmax = fmax(dmax, fabs(d[j]));
    }
    if (!(qp_worst <= qp_feas_tol)) { status = 2; break; }
    if (dmax <= step_tol && worst_viol <= viol_tol) { converged = 1; status = 0; memcpy(lam, lam_qp, sizeof lam); break; }
    /* l1 merit f + sum mu_i viol_i: an exact penalty once mu_i > |lambda_i| */
    casadi_real pen = 0, slope = 0;
    for (int i = 0; i < NG; ++i) { mu[i] = fmax(mu[i], 1.5 * fabs(lam_qp[i]) + 1e-8); pen += mu[i] * viol[i]; }
    for (int j = 0; j < N; ++j) slope += gf[j] * d[j];
    casadi_real phi0 = f + pen, rounding = 1e-14 * (1.0 + fabs(phi0));
    slope -= pen;
    casadi_real alpha = 1.0, worst_t = 0;
    int accepted = 0;
    while (alpha >= min_step) {
      for (int j = 0; j < N; ++j) xt[j] = x[j] + alpha * d[j];
      sqp_clip(xt, lbx, ubx, xt);
      a[0] = xt; a[1] = p;
      r[0] = &ft; r[1] = gt;
      if (SQP_MERIT(a, r, iw, w, 0)) break;
      worst_t = sqp_violation(gt, lbg, ubg, viol_t);
      casadi_real phit = ft;
      for (int i = 0; i < NG; ++i) phit += mu[i] * viol_t[i];
      if (phit <= phi0 + armijo * alpha * fmin(slope, 0.0) + rounding) { accepted = 1; break; }
      alpha *= 0.5;
    }
    if (!accepted) { status = 3; break; }
    casadi_real step = 0;
    for (int j = 0; j < N; ++j) { step = fmax(step, fabs(xt[j] - x[j])); x[j] = xt[j]; }
    if (alpha == 1.0 && step <= step_tol && worst_t <= viol_tol) {
      converged = 1; status = 0; memcpy(lam, lam_qp, sizeof lam); break;
    }
    for (int i = 0; i < NG; ++i) lam[i] += alpha * (lam_qp[i] - lam[i]);
    delta = alpha == 1.0 ? 0.1 * delta : fmin(1e4, fmax(10.0 * delta, 1e-2));
  }
  if (it > max_iter) it = max_iter;
  if (res[0]) memcpy(res[0], x, N * sizeof(casadi_real));
  if (res[1]) memcpy(res[1], lam, NG * sizeof(casadi_real));
  if (res[2]) { res[2][0] = converged; res[2][1] = it; res[2][2] = status; }
  return 0;
}
