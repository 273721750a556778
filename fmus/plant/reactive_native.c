/* The general plant's stepper in C: the same operations as fmus/plant/reactive.py's make_fast_rhs (without the
 * outputs' extra terms) and make_stepper, in the same order, so that the results are the same doubles.
 *
 * Built with -ffp-contract=off (no fused multiply-add) and -fno-builtin (sin and cos from the C library, as
 * Python's math.sin and math.cos call them, not folded into sincos); no -ffast-math. Every expression keeps
 * Python's left-to-right grouping of + and *; tests/plant/test_native.py holds the two paths to equality.
 *
 * The constants c[] are computed in Python (reactive._rhs_constants) and passed once; the layout of the
 * per-call buffer b[] is reactive_native.py's. */
#include <math.h>

enum {
    C_M_R, C_MHA, C_MHL, C_MB, C_MT, C_M_TE, C_HALF_M_TE, C_L1, C_L2, C_LD1, C_LD2, C_LC0, C_A0C, C_A1C, C_A2C,
    C_D00, C_D11C, C_MTL1S, C_D22, C_D12C, C_R0C, C_R1C, C_R2C, C_R12, C_MTL1, C_DMH, C_K0, C_KL, C_K1, C_K2,
    C_COUNT
};

/* flags */
#define F_FREE 1
#define F_REACTIVE 2
#define F_MUSCLE 4

/* buffer layout */
#define B_G 0       /* 10: x, y, psi, theta10, theta21, xd, yd, psid, om1, om2 */
#define B_W 10      /* 11: the energy integrals */
#define B_M 21      /* 2: M1, M2 */
#define B_CMD 23    /* 12: cmd1 (6), cmd2 (6) */
#define B_FLOW 35   /* 6 */
#define B_ACC 41    /* 6 */
#define B_DIR 47    /* 2: dx, dy */
#define B_COUNT 49

int robofish_layout(void) { return C_COUNT * 1000 + B_COUNT; }

typedef struct {
    double a[5];
    double flow_power, tx, ty, head_loss, body_loss, tail_loss, wake, lat_loss;
} Rates;

static void rhs(const double *c, int free_head, int reactive, int edge, int moving, int accelerating,
                const double *g, double M1, double M2, const double *flow, const double *flow_acc, Rates *out) {
    const double m_r = c[C_M_R], mha = c[C_MHA], mhl = c[C_MHL], mb = c[C_MB], mt = c[C_MT];
    const double m_te = c[C_M_TE], half_m_te = c[C_HALF_M_TE];
    const double L1 = c[C_L1], L2 = c[C_L2], Ld1 = c[C_LD1], Ld2 = c[C_LD2], Lc0 = c[C_LC0];
    const double a0c = c[C_A0C], a1c = c[C_A1C], a2c = c[C_A2C], d00 = c[C_D00], d11c = c[C_D11C];
    const double mtL1s = c[C_MTL1S], d22 = c[C_D22], d12c = c[C_D12C];
    const double r0c = c[C_R0C], r1c = c[C_R1C], r2c = c[C_R2C], r12 = c[C_R12], mtL1 = c[C_MTL1], dmh = c[C_DMH];
    const double k0 = c[C_K0], kl = c[C_KL], k1 = c[C_K1], k2 = c[C_K2];
    const double psi = g[2], th1 = g[3], th2 = g[4], xd = g[5], yd = g[6], psid = g[7], th1d = g[8], th2d = g[9];
    const double u0 = flow[0], v0 = flow[1], u1 = flow[2], v1 = flow[3], u2 = flow[4], v2 = flow[5];
    const double ph1a = psi + th1;
    const double ph2a = ph1a + th2;
    const double c0 = cos(psi), s0 = sin(psi);
    const double c1 = cos(ph1a), s1 = sin(ph1a);
    const double c2 = cos(ph2a), s2 = sin(ph2a);
    const double c21 = cos(th2), s21 = sin(th2);
    const double ph0 = psid;
    const double ph1 = psid + th1d;
    const double ph2 = ph1 + th2d;
    /* mass matrix in z = (xd, yd, ph0, ph1, ph2) */
    const double axx = m_r + mha * c0 * c0 + mhl * s0 * s0 + mb * s1 * s1 + mt * s2 * s2;
    const double axy = dmh * c0 * s0 - mb * s1 * c1 - mt * s2 * c2;
    const double ayy = m_r + mha * s0 * s0 + mhl * c0 * c0 + mb * c1 * c1 + mt * c2 * c2;
    const double C0x = -a0c * s0, C0y = a0c * c0;
    const double t = mtL1 * c21;
    const double C1x = a1c * s1 + t * s2, C1y = -a1c * c1 - t * c2;
    const double C2x = a2c * s2, C2y = -a2c * c2;
    const double d11 = d11c + mtL1s * c21 * c21;
    const double d12 = d12c * c21;
    /* velocity terms h_z */
    const double p0s = ph0 * ph0, p1s = ph1 * ph1, p2s = ph2 * ph2;
    double hx = -r0c * p0s * c0 + r1c * p1s * c1 + r2c * p2s * c2;
    double hy = -r0c * p0s * s0 + r1c * p1s * s1 + r2c * p2s * s2;
    double h0 = 0.0;
    double h1 = -r12 * p2s * s21;
    double h2 = r12 * p1s * s21;
    /* drag and edge forces Q_z */
    const double w0x = xd - u0;
    const double w0y = yd - v0;
    const double w0t = w0x * c0 + w0y * s0;
    const double f0 = -k0 * fabs(w0t) * w0t;
    double qx = f0 * c0, qy = f0 * s0;
    double flow_power = moving ? qx * u0 + qy * v0 : 0.0;
    const double head_loss = -f0 * w0t;
    double q0 = 0.0, q1 = 0.0, q2;
    double Tx, Ty;
    double lat_loss = 0.0;
    const double whx = w0x - Lc0 * ph0 * s0;
    const double why = w0y + Lc0 * ph0 * c0;
    const double wht = whx * c0 + why * s0;
    const double whn = -whx * s0 + why * c0;
    if (free_head) {
        const double fl = -kl * fabs(whn) * whn;
        qx -= fl * s0;
        qy += fl * c0;
        q0 += Lc0 * fl;
        if (moving) flow_power += fl * (-u0 * s0 + v0 * c0);
        lat_loss = -fl * whn;
    }
    const double w1x = xd + Ld1 * ph1 * s1 - u1;
    const double w1y = yd - Ld1 * ph1 * c1 - v1;
    const double wt1 = w1x * c1 + w1y * s1;
    const double wn1 = -w1x * s1 + w1y * c1;
    const double fn1 = -k1 * fabs(wn1) * wn1;
    const double w2x = xd + L1 * ph1 * s1 + Ld2 * ph2 * s2 - u2;
    const double w2y = yd - L1 * ph1 * c1 - Ld2 * ph2 * c2 - v2;
    const double wt2 = w2x * c2 + w2y * s2;
    const double wn2 = -w2x * s2 + w2y * c2;
    const double fn2 = -k2 * fabs(wn2) * wn2;
    const double F1x = -fn1 * s1, F1y = fn1 * c1;
    const double F2x = -fn2 * s2, F2y = fn2 * c2;
    qx += F1x + F2x;
    qy += F1y + F2y;
    q1 += -Ld1 * fn1 - L1 * c21 * fn2;
    q2 = -Ld2 * fn2;
    if (moving) flow_power += F1x * u1 + F1y * v1 + F2x * u2 + F2y * v2;
    Tx = F1x + F2x;
    Ty = F1y + F2y;
    const double body_loss = -fn1 * wn1;
    const double tail_loss = -fn2 * wn2;
    double wake = 0.0;
    double at0 = 0.0, an0 = 0.0, an1 = 0.0, an2 = 0.0;
    if (reactive) {
        if (accelerating) {
            const double ax0 = flow_acc[0], ay0 = flow_acc[1], ax1 = flow_acc[2], ay1 = flow_acc[3];
            const double ax2 = flow_acc[4], ay2 = flow_acc[5];
            at0 = ax0 * c0 + ay0 * s0;
            an0 = -ax0 * s0 + ay0 * c0;
            an1 = -ax1 * s1 + ay1 * c1;
            an2 = -ax2 * s2 + ay2 * c2;
        }
        const double fe = -mha * (Lc0 * p0s + at0) + ph0 * dmh * whn;
        const double fn = -mhl * an0 + ph0 * dmh * wht;
        hx += fe * c0 - fn * s0;
        hy += fe * s0 + fn * c0;
        h0 += Lc0 * fn - dmh * wht * whn;
        const double fbn = -mb * (an1 + ph1 * wt1);
        const double fbe = -mb * ph1 * wn1;
        hx += fbe * c1 - fbn * s1;
        hy += fbe * s1 + fbn * c1;
        h1 += -Ld1 * fbn + mb * wt1 * wn1;
        const double ftn = -mt * (L1 * p1s * s21 + an2 + ph2 * wt2);
        const double fte = -mt * ph2 * wn2;
        hx += fte * c2 - ftn * s2;
        hy += fte * s2 + ftn * c2;
        h1 += -L1 * (ftn * c21 + fte * s21);
        h2 += -Ld2 * ftn + mt * wt2 * wn2;
        if (edge) {
            const double ex = w2x + (L2 - Ld2) * ph2 * s2;
            const double ey = w2y - (L2 - Ld2) * ph2 * c2;
            const double eu = ex * c2 + ey * s2;
            const double ew = -ex * s2 + ey * c2;
            const double ft = half_m_te * ew * ew;
            const double fn_e = -m_te * ew * eu;
            const double Fex = ft * c2 - fn_e * s2, Fey = ft * s2 + fn_e * c2;
            qx += Fex;
            qy += Fey;
            q1 += -L1 * (-s1 * Fex + c1 * Fey);
            q2 += -L2 * fn_e;
            if (moving) flow_power += Fex * u2 + Fey * v2;
            wake = ft * eu;
            Tx += Fex;
            Ty += Fey;
        }
    }
    const double rx = qx - hx;
    const double ry = qy - hy;
    const double rp0 = q0 - h0 - M1;
    const double rp1 = q1 - h1 + M1 - M2;
    const double rp2 = q2 - h2 + M2;
    double vxd, vyd, p0dd, p1dd, p2dd;
    if (free_head) {
        const double det = axx * ayy - axy * axy;
        const double ia = ayy / det, ib = -axy / det, ic = axx / det;
        const double y0x = ia * C0x + ib * C0y, y0y = ib * C0x + ic * C0y;
        const double y1x = ia * C1x + ib * C1y, y1y = ib * C1x + ic * C1y;
        const double y2x = ia * C2x + ib * C2y, y2y = ib * C2x + ic * C2y;
        const double s00 = d00 - (C0x * y0x + C0y * y0y);
        const double s01 = -(C0x * y1x + C0y * y1y);
        const double s02 = -(C0x * y2x + C0y * y2y);
        const double s11 = d11 - (C1x * y1x + C1y * y1y);
        const double s12 = d12 - (C1x * y2x + C1y * y2y);
        const double s22 = d22 - (C2x * y2x + C2y * y2y);
        const double b0 = rp0 - (y0x * rx + y0y * ry);
        const double b1 = rp1 - (y1x * rx + y1y * ry);
        const double b2 = rp2 - (y2x * rx + y2y * ry);
        const double k00 = s11 * s22 - s12 * s12;
        const double k01 = s02 * s12 - s01 * s22;
        const double k02 = s01 * s12 - s02 * s11;
        const double k11 = s00 * s22 - s02 * s02;
        const double k12 = s01 * s02 - s00 * s12;
        const double k22 = s00 * s11 - s01 * s01;
        const double dets = s00 * k00 + s01 * k01 + s02 * k02;
        p0dd = (k00 * b0 + k01 * b1 + k02 * b2) / dets;
        p1dd = (k01 * b0 + k11 * b1 + k12 * b2) / dets;
        p2dd = (k02 * b0 + k12 * b1 + k22 * b2) / dets;
        vxd = ia * rx + ib * ry - (y0x * p0dd + y1x * p1dd + y2x * p2dd);
        vyd = ib * rx + ic * ry - (y0y * p0dd + y1y * p1dd + y2y * p2dd);
    } else {
        const double e00 = axx;
        const double e01 = C1x + C2x;
        const double e02 = C2x;
        const double e11 = d11 + 2.0 * d12 + d22;
        const double e12 = d12 + d22;
        const double e22 = d22;
        const double b0 = rx, b1 = rp1 + rp2, b2 = rp2;
        const double k00 = e11 * e22 - e12 * e12;
        const double k01 = e02 * e12 - e01 * e22;
        const double k02 = e01 * e12 - e02 * e11;
        const double k11 = e00 * e22 - e02 * e02;
        const double k12 = e01 * e02 - e00 * e12;
        const double k22 = e00 * e11 - e01 * e01;
        const double dete = e00 * k00 + e01 * k01 + e02 * k02;
        const double a1 = (k01 * b0 + k11 * b1 + k12 * b2) / dete;
        const double a2 = (k02 * b0 + k12 * b1 + k22 * b2) / dete;
        vxd = (k00 * b0 + k01 * b1 + k02 * b2) / dete;
        vyd = p0dd = 0.0;
        p1dd = a1;
        p2dd = a1 + a2;
    }
    if (reactive && (moving || accelerating)) {
        /* the moving water's work on the added masses: U.F_a + w.K_a A (docs/plant.md) */
        const double vt0 = vxd * c0 + vyd * s0;
        const double vn0 = -vxd * s0 + vyd * c0;
        double ut = u0 * c0 + v0 * s0, un = -u0 * s0 + v0 * c0;
        double Ft = -(mha * (vt0 - Lc0 * p0s - at0) + ph0 * dmh * whn);
        double Fn = -(mhl * (vn0 + Lc0 * p0dd - an0) + ph0 * dmh * wht);
        double rn;
        flow_power += ut * Ft + un * Fn + mha * wht * at0 + mhl * whn * an0;
        rn = -vxd * s1 + vyd * c1 - Ld1 * p1dd - an1;
        ut = u1 * c1 + v1 * s1;
        un = -u1 * s1 + v1 * c1;
        Fn = -mb * rn + mb * ph1 * wt1;
        Ft = mb * ph1 * wn1;
        flow_power += ut * Ft + un * Fn + mb * wn1 * an1;
        rn = -vxd * s2 + vyd * c2 - L1 * p1dd * c21 - L1 * p1s * s21 - Ld2 * p2dd - an2;
        ut = u2 * c2 + v2 * s2;
        un = -u2 * s2 + v2 * c2;
        Fn = -mt * rn + mt * ph2 * wt2;
        Ft = mt * ph2 * wn2;
        flow_power += ut * Ft + un * Fn + mt * wn2 * an2;
    }
    out->a[0] = vxd;
    out->a[1] = vyd;
    out->a[2] = p0dd;
    out->a[3] = p1dd - p0dd;
    out->a[4] = p2dd - p1dd;
    out->flow_power = flow_power;
    out->tx = Tx;
    out->ty = Ty;
    out->head_loss = head_loss;
    out->body_loss = body_loss;
    out->tail_loss = tail_loss;
    out->wake = wake;
    out->lat_loss = lat_loss;
}

static double pos(double v) { return v > 0.0 ? v : 0.0; }

/* RK4's weighted sum of the four stages' values, a + 2 (b + c) + d, grouped as the Python writes it. */
static double weighted(double a, double b, double c, double d) { return a + 2.0 * (b + c) + d; }

/* A stage's state: the step's start g0 advanced by h along the previous stage's rates, its velocities v (5) for the
 * coordinates and its accelerations a (5) for the velocities (the Python writes the four stages out). */
static void stage_state(const double *g0, const double *v, const double *a, double h, double *s) {
    for (int k = 0; k < 5; k++) {
        s[k] = g0[k] + h * v[k];
        s[5 + k] = g0[5 + k] + h * a[k];
    }
}

/* n RK4 substeps of dt [s]: b[B_G..] and b[B_W..] advance in place; see make_stepper's docstring. */
void robofish_advance(const double *c, int flags, double *b, int n, double dt) {
    const int free_head = flags & F_FREE, reactive = (flags & F_REACTIVE) != 0, muscle = (flags & F_MUSCLE) != 0;
    const int edge = c[C_M_TE] != 0.0;
    const double *flow = b + B_FLOW, *acc = b + B_ACC;
    int moving = 0, accelerating = 0;
    for (int k = 0; k < 6; k++) {
        if (flow[k] != 0.0) moving = 1;
        if (acc[k] != 0.0) accelerating = 1;
    }
    const double dx = b[B_DIR], dy = b[B_DIR + 1];
    double x = b[0], y = b[1], psi = b[2], th1 = b[3], th2 = b[4];
    double xd = b[5], yd = b[6], psid = b[7], om1 = b[8], om2 = b[9];
    double w1 = b[10], w2 = b[11], w1p = b[12], w2p = b[13], wu = b[14], wf = b[15];
    double dh = b[16], db = b[17], dtl = b[18], dw = b[19], dl = b[20];
    double M1 = b[B_M], M2 = b[B_M + 1];
    const double half = 0.5 * dt;
    const double sixth = dt / 6.0;
    const double *cmd = b + B_CMD;
    const double ka = cmd[0], kra = cmd[1], ga0 = cmd[2], ga1 = cmd[3], ga2 = 0.5 * cmd[4], ga3 = cmd[5];
    const double kb = cmd[6], krb = cmd[7], gb0 = cmd[8], gb1 = cmd[9], gb2 = 0.5 * cmd[10], gb3 = cmd[11];
    Rates A, B, C, D;
    double s[10];
    for (int i = 0; i < n; i++) {
        double ka_b = 0.0, ka_c = 0.0, kb_b = 0.0, kb_c = 0.0, ra_b = 0.0, ra_c = 0.0, rb_b = 0.0, rb_c = 0.0;
        if (muscle) {
            const double ta = i * dt, tb = i * dt + half, tc = i * dt + dt;
            const double ka_a = pos(ka + kra * ta), kb_a = pos(kb + krb * ta);
            ka_b = pos(ka + kra * tb);
            ka_c = pos(ka + kra * tc);
            kb_b = pos(kb + krb * tb);
            kb_c = pos(kb + krb * tc);
            const double ra_a = ga0 + ta * (ga1 + ta * (ga2 + ta * ga3 / 6.0));
            ra_b = ga0 + tb * (ga1 + tb * (ga2 + tb * ga3 / 6.0));
            ra_c = ga0 + tc * (ga1 + tc * (ga2 + tc * ga3 / 6.0));
            const double rb_a = gb0 + ta * (gb1 + ta * (gb2 + ta * gb3 / 6.0));
            rb_b = gb0 + tb * (gb1 + tb * (gb2 + tb * gb3 / 6.0));
            rb_c = gb0 + tc * (gb1 + tc * (gb2 + tc * gb3 / 6.0));
            M1 = ka_a * (ra_a - th1);
            M2 = kb_a * (rb_a - th2);
        }
        const double g0[10] = {x, y, psi, th1, th2, xd, yd, psid, om1, om2};
        double vb[5], vc[5]; /* the velocities of stages B and C */
        rhs(c, free_head, reactive, edge, moving, accelerating, g0, M1, M2, flow, acc, &A);
        const double P1a = M1 * om1, P2a = M2 * om2;
        const double Ua = (A.tx * dx + A.ty * dy) * (xd * dx + yd * dy);
        stage_state(g0, g0 + 5, A.a, half, s);
        if (muscle) {
            M1 = ka_b * (ra_b - s[3]);
            M2 = kb_b * (rb_b - s[4]);
        }
        rhs(c, free_head, reactive, edge, moving, accelerating, s, M1, M2, flow, acc, &B);
        const double P1b = M1 * s[8], P2b = M2 * s[9];
        const double Ub = (B.tx * dx + B.ty * dy) * (s[5] * dx + s[6] * dy);
        for (int k = 0; k < 5; k++) vb[k] = s[5 + k];
        stage_state(g0, vb, B.a, half, s);
        if (muscle) {
            M1 = ka_b * (ra_b - s[3]);
            M2 = kb_b * (rb_b - s[4]);
        }
        rhs(c, free_head, reactive, edge, moving, accelerating, s, M1, M2, flow, acc, &C);
        const double P1c = M1 * s[8], P2c = M2 * s[9];
        const double Uc = (C.tx * dx + C.ty * dy) * (s[5] * dx + s[6] * dy);
        for (int k = 0; k < 5; k++) vc[k] = s[5 + k];
        stage_state(g0, vc, C.a, dt, s);
        if (muscle) {
            M1 = ka_c * (ra_c - s[3]);
            M2 = kb_c * (rb_c - s[4]);
        }
        rhs(c, free_head, reactive, edge, moving, accelerating, s, M1, M2, flow, acc, &D);
        const double P1d = M1 * s[8], P2d = M2 * s[9];
        const double Ud = (D.tx * dx + D.ty * dy) * (s[5] * dx + s[6] * dy);
        x += sixth * weighted(xd, vb[0], vc[0], s[5]);
        y += sixth * weighted(yd, vb[1], vc[1], s[6]);
        psi += sixth * weighted(psid, vb[2], vc[2], s[7]);
        th1 += sixth * weighted(om1, vb[3], vc[3], s[8]);
        th2 += sixth * weighted(om2, vb[4], vc[4], s[9]);
        xd += sixth * weighted(A.a[0], B.a[0], C.a[0], D.a[0]);
        yd += sixth * weighted(A.a[1], B.a[1], C.a[1], D.a[1]);
        psid += sixth * weighted(A.a[2], B.a[2], C.a[2], D.a[2]);
        om1 += sixth * weighted(A.a[3], B.a[3], C.a[3], D.a[3]);
        om2 += sixth * weighted(A.a[4], B.a[4], C.a[4], D.a[4]);
        w1 += sixth * weighted(P1a, P1b, P1c, P1d);
        w2 += sixth * weighted(P2a, P2b, P2c, P2d);
        w1p += sixth * weighted(pos(P1a), pos(P1b), pos(P1c), pos(P1d));
        w2p += sixth * weighted(pos(P2a), pos(P2b), pos(P2c), pos(P2d));
        wu += sixth * weighted(Ua, Ub, Uc, Ud);
        wf += sixth * weighted(A.flow_power, B.flow_power, C.flow_power, D.flow_power);
        dh += sixth * weighted(A.head_loss, B.head_loss, C.head_loss, D.head_loss);
        db += sixth * weighted(A.body_loss, B.body_loss, C.body_loss, D.body_loss);
        dtl += sixth * weighted(A.tail_loss, B.tail_loss, C.tail_loss, D.tail_loss);
        dw += sixth * weighted(A.wake, B.wake, C.wake, D.wake);
        dl += sixth * weighted(A.lat_loss, B.lat_loss, C.lat_loss, D.lat_loss);
    }
    b[0] = x, b[1] = y, b[2] = psi, b[3] = th1, b[4] = th2;
    b[5] = xd, b[6] = yd, b[7] = psid, b[8] = om1, b[9] = om2;
    b[10] = w1, b[11] = w2, b[12] = w1p, b[13] = w2p, b[14] = wu, b[15] = wf;
    b[16] = dh, b[17] = db, b[18] = dtl, b[19] = dw, b[20] = dl;
    b[B_M] = M1, b[B_M + 1] = M2;
}
