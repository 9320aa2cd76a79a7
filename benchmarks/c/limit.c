/* The C yardstick of dipolarnav's benchmark (benchmarks/bench.py): a plain-C, scalar version
 * of the same closed loop (the dipolar navigation function, the discontinuous law (4) and the
 * model (2), see docs/mathematics.md), integrated with fixed-step classical RK4, no checks, no
 * recording. It was written for this project as a measuring stick of what one trajectory on
 * one core costs in straightforward compiled code; it is not part of the package. World: the
 * paper scenario's three obstacles (plus NOBS - 3 small ones on a circle of radius 120), start
 * [-9, 90, 30, 0, pi/4, -3pi/2], the gains k_u = 2e-3, k_z = 2e4, k_phi = 2 (the
 * reconstruction's check values), k = 4, eps = 0.1, vehicle radius 1; pow() for the powers.
 *
 * build: gcc -O3 -march=native -o limit benchmarks/c/limit.c -lm   (bench.py does this)
 * usage: limit STEPS DT [NOBS]   prints the final state (6 decimals) and ns per RK4 step
 *
 * The original header follows. */
/* Compiled scalar reference of the closed loop (dipolar NF + law (4) + model (2)),
 * fixed-step RK4: the practical ceiling for one trajectory on one core.
 * usage: limit STEPS DT [NOBS]   prints final state, ns per RK4 step */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define MAXO 64
static int m = 3;
static double oc[MAXO][3], orad[MAXO];
static const double R = 150.0, rv = 1.0, K = 4.0, EPS = 0.1, KU = 2e-3, KZ = 2e4, KP = 2.0;

static double sgn(double a) { return a >= 0 ? 1.0 : -1.0; }
static double wrap(double a) { double w = fmod(a + M_PI, 2 * M_PI); if (w < 0) w += 2 * M_PI; return w - M_PI; }

static void grad(const double *p, double *g) {
  double gam = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
  double H = EPS + p[0] * p[0];
  double gs[MAXO], G = 1.0;
  for (int i = 0; i < m; i++) {
    double dx = p[0] - oc[i][0], dy = p[1] - oc[i][1], dz = p[2] - oc[i][2], rr = rv + orad[i];
    gs[i] = dx * dx + dy * dy + dz * dz - rr * rr;
    G *= gs[i];
  }
  double dG[3] = {0, 0, 0};
  for (int i = 0; i < m; i++) {
    double pr = 1.0;
    for (int j = 0; j < m; j++) if (j != i) pr *= gs[j];
    for (int c = 0; c < 3; c++) dG[c] += 2 * (p[c] - oc[i][c]) * pr;
  }
  double Rb = R - rv, b0 = Rb * Rb - gam;
  double B = H * G * b0;
  double D = pow(gam, K) + B;
  double Dk = pow(D, 1.0 / K);
  for (int c = 0; c < 3; c++) {
    double dH = c == 0 ? 2 * p[0] : 0.0;
    double dB = dH * G * b0 + H * dG[c] * b0 + H * G * (-2 * p[c]);
    double dD = K * pow(gam, K - 1) * 2 * p[c] + dB;
    g[c] = 2 * p[c] / Dk - gam / K / (Dk * D) * dD;
  }
}

static void rhs(const double *s, double *ds) {
  double g[3];
  grad(s, g);
  double sx = sgn(s[0]);
  double F1 = KU * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]) + KZ * (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
  double c2 = cos(s[4]), s2 = sin(s[4]), c3 = cos(s[5]), s3 = sin(s[5]);
  double hx = c3 * c2, hy = s3 * c2, hz = -s2;
  double u = -sgn(hx * g[0] + hy * g[1] + hz * g[2]) * F1;
  double f3d = atan2(sx * g[1], sx * g[0]);
  double f2d = atan2(-sx * g[2], hypot(g[0], g[1]));
  double w2 = KP * wrap(f2d - s[4]), w3 = KP * wrap(f3d - s[5]);
  double f1d = atan2(sx * c2 * w3, sx * w2);
  double w1 = KP * wrap(f1d - s[3]);
  ds[0] = hx * u; ds[1] = hy * u; ds[2] = hz * u; ds[3] = w1; ds[4] = w2; ds[5] = w3;
}

int main(int argc, char **argv) {
  long steps = argc > 1 ? atol(argv[1]) : 100000;
  double dt = argc > 2 ? atof(argv[2]) : 0.01;
  m = argc > 3 ? atoi(argv[3]) : 3;
  double base[3][4] = {{-33, 91, 23, 10}, {-26, 8, 7, 7}, {-81, -67, -25, 19}};
  for (int i = 0; i < m; i++) {
    if (i < 3) { for (int c = 0; c < 3; c++) oc[i][c] = base[i][c]; orad[i] = base[i][3]; }
    else { oc[i][0] = 120 * cos(i); oc[i][1] = 120 * sin(i); oc[i][2] = 10.0 * (i % 5) - 20; orad[i] = 2; }
  }
  double s[6] = {-9, 90, 30, 0, M_PI / 4, -3 * M_PI / 2}, k1[6], k2[6], k3[6], k4[6], t[6];
  struct timespec a, b;
  clock_gettime(CLOCK_MONOTONIC, &a);
  for (long n = 0; n < steps; n++) {
    rhs(s, k1);
    for (int i = 0; i < 6; i++) t[i] = s[i] + dt / 2 * k1[i];
    rhs(t, k2);
    for (int i = 0; i < 6; i++) t[i] = s[i] + dt / 2 * k2[i];
    rhs(t, k3);
    for (int i = 0; i < 6; i++) t[i] = s[i] + dt * k3[i];
    rhs(t, k4);
    for (int i = 0; i < 6; i++) s[i] += dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
  }
  clock_gettime(CLOCK_MONOTONIC, &b);
  double ns = ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / steps;
  printf("final %.6f %.6f %.6f %.6f %.6f %.6f\n", s[0], s[1], s[2], s[3], s[4], s[5]);
  printf("ns_per_rk4_step %.1f\n", ns);
  return 0;
}
