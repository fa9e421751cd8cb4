/* StateValidator.batch in C: the certified clearance of many configurations (hrmopt.fastclearance).
 *
 * This file is appended to the C that CasADi generates for the robot's link ends q -> P_1 .. P_(n+1)
 * (3 x (n+1), column-major); the Python side defines, before it:
 *   FC_NQ, FC_NL, FC_NPIECE, FC_COARSE       sizes: configuration, links, centerline pieces, coarse parts
 *   FC_MAX_DEPTH                              bisections of a link, at most (the certifier's max_depth)
 *   FC_ENDS, FC_SZ_ARG, FC_SZ_RES, FC_SZ_IW, FC_SZ_W   the generated function and its work sizes
 *   FC_DRIVER                                 the name of the exported entry point
 *   fc_radius, fc_offset, fc_dsafe, fc_kappa  R, the capsule offset r + tol_mesh, D_safe [m], the curvature
 *                                             bound of the certificate [1/m]
 *   fc_tolerance, fc_rounding                 the certifier's tolerance_m, the rounding margin ROUNDING_M [m]
 *   fc_length[FC_NL], fc_fine[FC_NL]          link lengths [m] and fine parts per link
 *   fc_kind[FC_NPIECE], fc_piece[FC_NPIECE][12]  the extended centerline: 0 line (p0, t, lo, hi),
 *                                             1 arc (C, e1 = -d, e2 = t0, R_b, cos phi, sin phi)
 *
 * The values are those of the two stages described in fastclearance.py, with the same formulas,
 * and of the certifier's branch and bound for links through the wall. What C adds is pruning: the
 * largest squared centerline distance over a link's points is
 * max_k min_i d2_i(p_k), and one piece's d2_i(p) is an upper bound of min_i d2_i(p). A point whose
 * value on the piece closest to its neighbour is not above the running maximum cannot raise it, so
 * only points that might are evaluated against every piece. The maximum found is exact (the same
 * value as evaluating every point against every piece, which prune = 0 does for tests).
 */
#include <math.h>

/* Squared distance [m^2] of p to centerline piece i (HUGE_VAL outside an arc's wedge: a neighbouring
 * line is then never farther). */
static double fc_piece_d2(int i, const double* p) {
  const double* c = fc_piece[i];
  double rx = p[0] - c[0], ry = p[1] - c[1], rz = p[2] - c[2];
  double r2 = rx * rx + ry * ry + rz * rz;
  if (fc_kind[i] == 0) {
    double w = rx * c[3] + ry * c[4] + rz * c[5];
    double u = w < c[6] ? c[6] : w;
    u = u > c[7] ? c[7] : u;
    return r2 - 2.0 * u * w + u * u;
  }
  double a2 = rx * c[3] + ry * c[4] + rz * c[5];
  double a1 = rx * c[6] + ry * c[7] + rz * c[8];
  if (a1 >= 0.0 && a1 * c[10] - a2 * c[11] <= 0.0) return r2 - 2.0 * c[9] * sqrt(a1 * a1 + a2 * a2) + c[9] * c[9];
  return HUGE_VAL;
}

/* Exact squared distance of p to the centerline; *hint: the piece to try first, set to the closest. */
static double fc_exact_d2(const double* p, int* hint) {
  int best_i = *hint;
  double best = fc_piece_d2(best_i, p);
  for (int i = 0; i < FC_NPIECE; ++i) {
    if (i == *hint) continue;
    double v = fc_piece_d2(i, p);
    if (v < best) { best = v; best_i = i; }
  }
  *hint = best_i;
  return best;
}

/* Largest of m2 and the squared distances of the interior points a + (k / parts)(b - a), 0 < k < parts. */
static double fc_link_max_d2(const double* a, const double* b, int parts, double m2, int hint, int prune) {
  double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  for (int k = 1; k < parts; ++k) {
    double f = (double)k / parts;
    double p[3] = {a[0] + f * ab[0], a[1] + f * ab[1], a[2] + f * ab[2]};
    if (prune && fc_piece_d2(hint, p) <= m2) continue; /* an upper bound of its d2: it cannot raise m2 */
    double v = fc_exact_d2(p, &hint);
    if (v > m2) m2 = v;
  }
  return m2;
}

static double fc_min(double a, double b) { return a < b ? a : b; }
static double fc_max(double a, double b) { return a > b ? a : b; }

/* Capsule clearance R - offset - d [m] of a point at squared centerline distance d2. */
static double fc_capsule(double d2) { return fc_radius - fc_offset - sqrt(fc_max(d2, 0.0)); }

/* The certified lower bound of a link's clearance from its largest squared distance m2 over points
 * h apart: kappa h^2 / 8 below the upper bound where the curvature bound holds, else h / 2. */
static double fc_link_lower(double m2, double h, double* upper, int* lipschitz) {
  double u = fc_capsule(m2);
  int usable = u - h / 2.0 >= -fc_offset;
  *upper = u;
  *lipschitz = !usable;
  return usable ? u - fc_kappa * h * h / 8.0 : u - h / 2.0;
}

/* The certifier's bound of a span h long with clearances a, b at its ends (certificate._best_bound):
 * the 1-Lipschitz bound, or the curvature bound (g'' >= -kappa h^2) where it holds and is tighter. */
static double fc_span_bound(double a, double b, double h) {
  double ends = fc_min(a, b);
  double lip = ends, u = (a - b + h) / (2.0 * h);
  if (h > 0.0 && u > 0.0 && u < 1.0) lip = a - h * u;
  double c = fc_kappa * h * h / 2.0, chord = ends;
  if (c > 0.0) {
    double v = (a - b + c) / (2.0 * c);
    if (v > 0.0 && v < 1.0) chord = a - c * v * v;
  }
  return (ends - h / 2.0 >= -fc_offset && chord > lip) ? chord : lip;
}

/* Capsule clearance of the point a + t (b - a) of a link axis. */
static double fc_axis_value(const double* a, const double* b, double t, int* hint) {
  double p[3] = {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])};
  return fc_capsule(fc_exact_d2(p, hint));
}

/* A span [t0, t1] of a link axis (fractions of its length), its end clearances and bisection depth. */
typedef struct { double t0, t1, g0, g1; int depth; } fc_span_t;

/* The certifier's branch and bound on one link (Certifier.element_bounds): split in 8, then in 4,
 * every span whose bound is below *best - tolerance / 2, at most FC_MAX_DEPTH times; *best, the
 * smallest evaluated clearance of the configuration, falls with every new point. The link's
 * certified lower bound: the smallest bound of the spans kept. */
static double fc_refine_link(const double* a, const double* b, double length, double g0, double g1,
                             double* best, int hint) {
  fc_span_t stack[8 + 3 * FC_MAX_DEPTH];
  int top = 0;
  double lower = HUGE_VAL, g[9];
  g[0] = g0;
  g[8] = g1;
  for (int k = 1; k < 8; ++k) {
    g[k] = fc_axis_value(a, b, k / 8.0, &hint);
    if (g[k] < *best) *best = g[k];
  }
  for (int k = 7; k >= 0; --k) stack[top++] = (fc_span_t){k / 8.0, (k + 1) / 8.0, g[k], g[k + 1], 1};
  while (top > 0) {
    fc_span_t s = stack[--top];
    double bound = fc_span_bound(s.g0, s.g1, length * (s.t1 - s.t0));
    if (!(bound < *best - 0.5 * fc_tolerance) || s.depth == FC_MAX_DEPTH) {
      if (bound < lower) lower = bound;
      continue;
    }
    double h[5] = {s.g0, 0.0, 0.0, 0.0, s.g1}, dt = (s.t1 - s.t0) / 4.0;
    for (int k = 1; k < 4; ++k) {
      h[k] = fc_axis_value(a, b, s.t0 + k * dt, &hint);
      if (h[k] < *best) *best = h[k];
    }
    for (int k = 3; k >= 0; --k)
      stack[top++] = (fc_span_t){s.t0 + k * dt, s.t0 + (k + 1) * dt, h[k], h[k + 1], s.depth + 1};
  }
  return lower;
}

/* One configuration: its value; *refined = 1 where a link had to be bisected. With sign_only, a
 * configuration whose smallest evaluated clearance is below -tolerance (invalid whatever the rest)
 * gets that upper bound instead of its value (for StateValidator.valid_batch). */
static void fc_state(const double* q, int prune, int sign_only, double* value, unsigned char* refined) {
  const double* arg[FC_SZ_ARG + 1];
  double* res[FC_SZ_RES + 1];
  casadi_int iw[FC_SZ_IW + 1];
  double w[FC_SZ_W + 1];
  double ends[3 * (FC_NL + 1)], d2[FC_NL + 1], lower[FC_NL], loose[FC_NL];
  int hints[FC_NL + 1];
  arg[0] = q;
  res[0] = ends;
  FC_ENDS(arg, res, iw, w, 0);
  int hint = 0;
  for (int j = 0; j <= FC_NL; ++j) {
    d2[j] = fc_exact_d2(ends + 3 * j, &hint);
    hints[j] = hint;
  }
  double m2_joints = d2[1]; /* joint centres P_2 .. P_(n+1): exact there */
  for (int j = 2; j <= FC_NL; ++j) m2_joints = fc_max(m2_joints, d2[j]);
  double joints = fc_radius - fc_dsafe - sqrt(fc_max(m2_joints, 0.0));
  double v_up = joints, upper;
  int lipschitz;
  for (int l = 0; l < FC_NL; ++l) { /* the coarse stage */
    double m2 = fc_link_max_d2(ends + 3 * l, ends + 3 * (l + 1), FC_COARSE, fc_max(d2[l], d2[l + 1]), hints[l], prune);
    lower[l] = fc_link_lower(m2, fc_length[l] / FC_COARSE, &upper, &lipschitz);
    v_up = fc_min(v_up, upper);
  }
  if (sign_only && v_up < -fc_tolerance - fc_rounding) { /* the exact value is <= v_up: invalid */
    *value = v_up;
    *refined = 0;
    return;
  }
  double tight = joints, best = v_up; /* best: the smallest clearance of an evaluated point */
  int n_loose = 0;
  for (int l = 0; l < FC_NL; ++l) {
    loose[l] = HUGE_VAL;
    if (!(lower[l] < v_up)) { /* not a candidate: its coarse bound is >= v_up >= the exact value */
      tight = fc_min(tight, lower[l]);
      continue;
    }
    double m2 = fc_link_max_d2(ends + 3 * l, ends + 3 * (l + 1), fc_fine[l], fc_max(d2[l], d2[l + 1]), hints[l],
                               prune); /* the fine stage */
    double fine = fc_link_lower(m2, fc_length[l] / fc_fine[l], &upper, &lipschitz);
    best = fc_min(best, upper);
    if (lipschitz) {
      loose[l] = fine;
      ++n_loose;
    } else {
      tight = fc_min(tight, fine);
    }
  }
  *value = tight;
  *refined = 0;
  for (int l = 0; n_loose > 0 && l < FC_NL; ++l) { /* links through the wall: h / 2 is not within tolerance */
    if (!(loose[l] < *value)) continue; /* not the minimum */
    if (!(loose[l] < best - 0.5 * fc_tolerance)) { /* within tolerance already */
      *value = loose[l];
      continue;
    }
    const double *a = ends + 3 * l, *b = ends + 3 * (l + 1);
    *value = fc_min(*value, fc_refine_link(a, b, fc_length[l], fc_capsule(d2[l]), fc_capsule(d2[l + 1]), &best,
                                           hints[l]));
    *refined = 1;
  }
}

/* Values of n configurations (row-major n x FC_NQ); returns how many needed a bisection (refined).
 * sign_only: see fc_state. */
CASADI_SYMBOL_EXPORT long long FC_DRIVER(const double* qs, long long n, int prune, int sign_only,
                                         double* values, unsigned char* refined) {
  long long count = 0;
  for (long long i = 0; i < n; ++i) {
    fc_state(qs + i * FC_NQ, prune, sign_only, values + i, refined + i);
    count += refined[i];
  }
  return count;
}
