// The spatial grasp model (see spatial_grasp.hpp; the Python reference is
// dexik.kinematics.contact.Contact._evaluate_spatial and the local_geometry of
// dexik.kinematics.surface's Plane, Sphere and Cylinder, formula for formula).
#include "spatial_grasp.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "freehand_step.hpp"  // rotation_log (dexik.spatial.rotation_log)

namespace dexik {
namespace {

constexpr double kDegeneracyTol = 1e-10;        // dexik.kinematics.surface.DEGENERACY_TOL
constexpr double kEulerSingularityCos = 1e-3;  // dexik.spatial.EULER_SINGULARITY_COS

// c (3), dc (3x2 row-major), R (3x3 row-major), C (3x2 row-major) of the chart at xi; false
// where the chart is degenerate
bool local_geometry(const SpatialContactConsts& k, const double* xi, double* c, double* dc,
                    double* R, double* C, std::string& why) {
    const double u = xi[0], v = xi[1];
    switch (k.surface) {
        case kPlane:
            for (int i = 0; i < 3; ++i) {
                c[i] = k.center[i] + u * k.a[i] + v * k.b[i];
                dc[2 * i] = k.a[i];
                dc[2 * i + 1] = k.b[i];
                C[2 * i] = C[2 * i + 1] = 0.0;
            }
            std::copy(k.frame_R, k.frame_R + 9, R);
            return true;
        case kSphere: {
            const double cu = std::cos(u), su = std::sin(u), cv = std::cos(v), sv = std::sin(v);
            const double r = k.radius;
            if (r * std::fabs(cv) < kDegeneracyTol) {
                char buf[160];
                std::snprintf(buf, sizeof buf,
                              "degenerate chart at xi = [%.17g, %.17g] (a sphere's pole)", u, v);
                why = buf;
                return false;
            }
            const double sg = cv > 0 ? 1.0 : -1.0;
            c[0] = k.center[0] + r * (cv * cu);
            c[1] = k.center[1] + r * (cv * su);
            c[2] = k.center[2] + r * sv;
            const double d[6] = {-r * cv * su, -r * sv * cu, r * cv * cu, -r * sv * su, 0.0, r * cv};
            std::copy(d, d + 6, dc);
            const double RR[9] = {-sg * su, -sv * cu, sg * cv * cu, sg * cu, -sv * su,
                                  sg * cv * su, 0.0,      cv,       sg * sv};
            std::copy(RR, RR + 9, R);
            const double CC[6] = {0.0, su, 0.0, -cu, 1.0, 0.0};
            std::copy(CC, CC + 6, C);
            return true;
        }
        default: {  // cylinder
            const double cu = std::cos(u), su = std::sin(u), r = k.radius;
            const double* E = k.E;
            const double loc[3] = {r * cu, r * su, v};
            const double tl[3] = {-su, cu, 0.0};
            const double nl[3] = {cu, su, 0.0};
            for (int i = 0; i < 3; ++i) {
                const double* Ei = E + 3 * i;
                c[i] = k.center[i] + (Ei[0] * loc[0] + Ei[1] * loc[1] + Ei[2] * loc[2]);
                const double tu = Ei[0] * tl[0] + Ei[1] * tl[1] + Ei[2] * tl[2];
                dc[2 * i] = r * tu;
                dc[2 * i + 1] = Ei[2];
                R[3 * i] = tu;
                R[3 * i + 1] = Ei[2];
                R[3 * i + 2] = Ei[0] * nl[0] + Ei[1] * nl[1] + Ei[2] * nl[2];
                C[2 * i] = Ei[2];
                C[2 * i + 1] = 0.0;
            }
            return true;
        }
    }
}

// C = A B (3x3, row-major)
inline void mul33(const double* A, const double* B, double* C) {
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

}  // namespace

std::size_t spatial_grasp_output_size(const SpatialGraspConsts& c) {
    const std::size_t N = c.N, nv = c.nv;
    return 6 * N * nv + (9 + 3 + 3 + 2 + 9 + 3 + 3 + 36) * N;
}

void spatial_grasp_output(const SpatialGraspConsts& c, const SpatialGraspEval& e, double* out) {
    const std::size_t N = c.N;
    out = std::copy(e.J.begin(), e.J.end(), out);
    for (const auto* v : {&e.R_f, &e.p_f, &e.theta, &e.xi, &e.R_o, &e.o_o, &e.r})
        out = std::copy(v->begin(), v->end(), out);
    for (std::size_t i = 0; i < N; ++i, out += 36) {
        std::fill(out, out + 36, 0.0);
        for (int d = 0; d < 6; ++d) out[7 * d] = 1.0;
        const double rx = e.r[3 * i], ry = e.r[3 * i + 1], rz = e.r[3 * i + 2];
        // -S(r) in the upper right block
        out[4] = rz;
        out[5] = -ry;
        out[6 + 3] = -rz;
        out[6 + 5] = rx;
        out[12 + 3] = ry;
        out[12 + 4] = -rx;
    }
}

void spatial_grasp_closure(const SpatialGraspConsts& c, const SpatialGraspEval& e, double* out) {
    const double* R0 = e.R_o.data();
    for (int i = 1; i < c.N; ++i, out += 6) {
        const double* Ri = &e.R_o[9 * i];
        double M[9];  // R_o,i R_o,0^T
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b)
                M[3 * a + b] = Ri[3 * a] * R0[3 * b] + Ri[3 * a + 1] * R0[3 * b + 1] +
                               Ri[3 * a + 2] * R0[3 * b + 2];
        for (int a = 0; a < 3; ++a) out[a] = e.o_o[3 * i + a] - e.o_o[a];
        rotation_log(M, out + 3);
    }
}

bool spatial_grasp_evaluate(const SpatialGraspConsts& c, const double* x, SpatialGraspEval& e,
                            std::string& why) {
    const int N = c.N, nv = c.nv, n = c.n;
    spatial_forward(c.tree, x, e.state);
    e.J.assign(static_cast<std::size_t>(6) * N * nv, 0.0);
    e.R_f.resize(9 * N);
    e.p_f.resize(3 * N);
    e.theta.resize(3 * N);
    e.xi.resize(2 * N);
    e.R_o.resize(9 * N);
    e.o_o.resize(3 * N);
    e.r.resize(3 * N);
    std::vector<double> J6(static_cast<std::size_t>(6) * n);
    for (int i = 0; i < N; ++i) {
        const SpatialContactConsts& k = c.contacts[i];
        double* th = &e.theta[3 * i];
        double* xi = &e.xi[2 * i];
        std::copy(k.theta0, k.theta0 + 3, th);
        std::copy(k.xi0, k.xi0 + 2, xi);
        for (int j = 0; j < k.n_theta; ++j) th[j] = x[k.col + j];
        for (int j = 0; j < k.n_xi; ++j) xi[j] = x[k.col + k.n_theta + j];
        const double c1 = std::cos(th[0]), s1 = std::sin(th[0]);
        const double c2 = std::cos(th[1]), s2 = std::sin(th[1]);
        const double c3 = std::cos(th[2]), s3 = std::sin(th[2]);
        if (std::fabs(c2) < kEulerSingularityCos) {
            char buf[160];
            std::snprintf(buf, sizeof buf,
                          "contact %d: T(theta) is near-singular (theta2 = %+.6f)", i, th[1]);
            why = buf;
            return false;
        }
        double cpt[3], dc[6], Rco[9], C[6];
        if (!local_geometry(k, xi, cpt, dc, Rco, C, why)) {
            why = "contact " + std::to_string(i) + ": " + why;
            return false;
        }
        const Pose& F = e.state.frame[k.frame];
        double* Rf = &e.R_f[9 * i];
        std::copy(F.R, F.R + 9, Rf);
        std::copy(F.p, F.p + 3, &e.p_f[3 * i]);
        // R_c^f(theta) = Rx Ry Rz (contact.py's _euler_xyz)
        const double Rth[9] = {c2 * c3,
                               -c2 * s3,
                               s2,
                               s1 * s2 * c3 + c1 * s3,
                               c1 * c3 - s1 * s2 * s3,
                               -s1 * c2,
                               s1 * s3 - c1 * s2 * c3,
                               c1 * s2 * s3 + s1 * c3,
                               c1 * c2};
        double Rc[9];
        mul33(Rf, Rth, Rc);
        double* Ro = &e.R_o[9 * i];
        for (int a = 0; a < 3; ++a)  // R_o = R_c R_c^o^T
            for (int b = 0; b < 3; ++b)
                Ro[3 * a + b] = Rc[3 * a] * Rco[3 * b] + Rc[3 * a + 1] * Rco[3 * b + 1] +
                                Rc[3 * a + 2] * Rco[3 * b + 2];
        double* r = &e.r[3 * i];
        for (int a = 0; a < 3; ++a) {
            r[a] = Ro[3 * a] * cpt[0] + Ro[3 * a + 1] * cpt[1] + Ro[3 * a + 2] * cpt[2];
            e.o_o[3 * i + a] = F.p[a] - r[a];
        }
        // J~_i: the finger Jacobian in the joint columns, J_eta in the contact's columns
        spatial_frame_jacobian(c.tree, e.state, k.frame, J6.data());
        double* Ji = e.J.data() + static_cast<std::size_t>(6) * i * nv;
        for (int row = 0; row < 6; ++row)
            std::copy(J6.begin() + row * n, J6.begin() + (row + 1) * n, Ji + row * nv);
        const double T[9] = {1.0, 0.0, s2, 0.0, c1, -s1 * c2, 0.0, s1, c1 * c2};
        double RT[9];
        mul33(Rf, T, RT);
        for (int a = 0; a < 3; ++a)
            for (int j = 0; j < k.n_theta; ++j) Ji[(3 + a) * nv + k.col + j] = RT[3 * a + j];
        if (k.n_xi) {
            for (int a = 0; a < 3; ++a)
                for (int j = 0; j < 2; ++j) {
                    double p = 0.0, q = 0.0;
                    for (int b = 0; b < 3; ++b) {
                        p += Ro[3 * a + b] * -dc[2 * b + j];
                        q += Ro[3 * a + b] * -C[2 * b + j];
                    }
                    Ji[a * nv + k.col + k.n_theta + j] = p;
                    Ji[(3 + a) * nv + k.col + k.n_theta + j] = q;
                }
        }
    }
    return true;
}

}  // namespace dexik
