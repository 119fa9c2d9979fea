/* The paper's Case 2 (Ge, Hang & Woon 1997, Section VI) entirely in C: the exported controller
 * (adaptarm export configs/ge1997_case2.toml --out DIR), the 2-link plant of eq. 6.1 with a 0.5 kg
 * tip payload from t = 4 s, and the paper's co-simulation: one RK4 step of 1 ms over the joint state
 * and the weights together (the weights' derivative is the adaptation law, adaptarm_eval).
 *
 *   cc -std=c99 -O2 -I DIR examples/c/ge1997_case2.c DIR/adaptarm_controller.c -lm -o case2 && ./case2
 *
 * Prints the tracking metrics as JSON: rms error over the run, over [0, 4) s and [4, 10] s, final. */
#include <math.h>
#include <stdio.h>
#include "adaptarm_controller.h"

#if ADAPTARM_N != 2 || ADAPTARM_M != 2 || !ADAPTARM_PLANAR
#error "this example needs the 2-link arm's exported controller (configs/ge1997_case2.toml)"
#endif

#define NY (4 + ADAPTARM_NS)
static const double P[5] = {1.66, 0.42, 0.63, 3.75, 1.25}, L1 = 1.0, L2 = 1.0, G = 9.8;
static const double PI = 3.141592653589793, CX = 1.0, CY = 1.0, RADIUS = 0.2, OMEGA = 3.141592653589793;

static void reference(double t, double xd[2], double vd[2], double ad[2])
{
    double c = cos(OMEGA * t), s = sin(OMEGA * t);
    xd[0] = CX + RADIUS * c;
    xd[1] = CY + RADIUS * s;
    vd[0] = -RADIUS * OMEGA * s;
    vd[1] = RADIUS * OMEGA * c;
    ad[0] = -RADIUS * OMEGA * OMEGA * c;
    ad[1] = -RADIUS * OMEGA * OMEGA * s;
}

/* dy/dt of [q, qd, w]: the plant (eq. 6.1, M = P + payload [l1², l2², l1 l2, l1, l2]) under the law */
static void rhs(double t, const double *y, double payload, double *dy)
{
    const double Lv[5] = {L1 * L1, L2 * L2, L1 * L2, L1, L2};
    double Mp[5], tau[2], x[2], J[4], xd[2], vd[2], ad[2], D[2][2], h[2], det;
    adaptarm_state s;
    int i;
    for (i = 0; i < 5; ++i) Mp[i] = P[i] + payload * Lv[i];
    for (i = 0; i < ADAPTARM_NS; ++i) s.w[i] = y[4 + i];
    reference(t, xd, vd, ad);
    adaptarm_kinematics(y, x, J);
    adaptarm_eval(&s, y, y + 2, x, J, xd, vd, ad, tau, dy + 4);
    D[0][0] = Mp[0] + Mp[1] + 2 * Mp[2] * cos(y[1]);
    D[0][1] = D[1][0] = Mp[1] + Mp[2] * cos(y[1]);
    D[1][1] = Mp[1];
    h[0] = -Mp[2] * y[3] * sin(y[1]) * y[2] - Mp[2] * (y[2] + y[3]) * sin(y[1]) * y[3]
           + G * (Mp[3] * cos(y[0]) + Mp[4] * cos(y[0] + y[1]));
    h[1] = Mp[2] * y[2] * sin(y[1]) * y[2] + G * Mp[4] * cos(y[0] + y[1]);
    det = D[0][0] * D[1][1] - D[0][1] * D[1][0];
    dy[0] = y[2];
    dy[1] = y[3];
    dy[2] = (D[1][1] * (tau[0] - h[0]) - D[0][1] * (tau[1] - h[1])) / det;
    dy[3] = (-D[1][0] * (tau[0] - h[0]) + D[0][0] * (tau[1] - h[1])) / det;
}

int main(void)
{
    static double y[NY], k1[NY], k2[NY], k3[NY], k4[NY], tmp[NY];
    const double dt = 1e-3;
    const long steps = 10000, event = 4000;
    double sum = 0.0, sum_a = 0.0, sum_b = 0.0, last = 0.0;
    long na = 0, nb = 0, k;
    int i;
    adaptarm_state s0;
    adaptarm_init(&s0);
    y[0] = 0.0;       /* q(0) = (0, pi/2): the tip at x = (1, 1), elbow positive */
    y[1] = PI / 2;
    y[2] = y[3] = 0.0;
    for (i = 0; i < ADAPTARM_NS; ++i) y[4 + i] = s0.w[i];
    for (k = 0; k <= steps; ++k) {
        double t = k * dt, x[2], J[4], xd[2], vd[2], ad[2], e2, payload = k >= event ? 0.5 : 0.0;
        adaptarm_kinematics(y, x, J);
        reference(t, xd, vd, ad);
        e2 = (xd[0] - x[0]) * (xd[0] - x[0]) + (xd[1] - x[1]) * (xd[1] - x[1]);
        sum += e2;
        if (t < 4.0 - 1e-12) { sum_a += e2; ++na; } else { sum_b += e2; ++nb; }
        last = sqrt(e2);
        if (k == steps) break;
        rhs(t, y, payload, k1);
        for (i = 0; i < NY; ++i) tmp[i] = y[i] + 0.5 * dt * k1[i];
        rhs(t + 0.5 * dt, tmp, payload, k2);
        for (i = 0; i < NY; ++i) tmp[i] = y[i] + 0.5 * dt * k2[i];
        rhs(t + 0.5 * dt, tmp, payload, k3);
        for (i = 0; i < NY; ++i) tmp[i] = y[i] + dt * k3[i];
        rhs(t + dt, tmp, payload, k4);
        for (i = 0; i < NY; ++i) y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    printf("{\"rms_error\": %.17g, \"rms_error_0_4\": %.17g, \"rms_error_4_10\": %.17g, \"final_error\": %.17g}\n",
           sqrt(sum / (steps + 1)), sqrt(sum_a / na), sqrt(sum_b / nb), last);
    return 0;
}
