// The spatial grasp model in one call (dexik.kinematics.grasp.GraspModel._evaluate_spatial with
// dexik.kinematics.contact.Contact._evaluate_spatial and the closed-form
// Surface.local_geometry of the plane, the sphere and the cylinder; paper section II-B):
//
//   hand (spatial.hpp, eq. 1):  T_f, J_f (6 x n) of every contact's fingertip frame
//   chart:   c(xi), dc/dxi, the Gauss frame R_c^o(xi), C(xi) of eq. (4)
//   object through finger i:  R_o,i = R_f R_c^f(theta) R_c^o(xi)^T,  o_o,i = p_f - R_o,i c(xi)
//   eq. (9): J~_i = [J_f, J_eta_i] with J_eta = [J_theta, -J_xi] over the varying components,
//            J_theta = [0; R_f T(theta)] (eq. 8), J_xi = [R_o dc/dxi; R_o C] (eq. 5),
//            G_i^T = [[I, -S(r)], [0, I]], r = R_o c(xi)
//
// with R_c^f(theta) = Rx(t1) Ry(t2) Rz(t3) and T(theta) = [e_x, Rx(t1) e_y, Rx(t1) Ry(t2) e_z].
// The contact variables of contact i sit at columns [col_i, col_i + n_theta + n_xi) of x:
// theta first (all three for point and hard contacts, theta1..2 for soft ones), then xi (both
// for a point contact); the components that do not vary keep their constant values.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "spatial.hpp"

namespace dexik {

enum SurfaceKind : int { kPlane = 0, kSphere = 1, kCylinder = 2 };

struct SpatialContactConsts {
    int frame = 0;  // the fingertip frame's index in the tree
    int surface = kSphere;
    // plane: origin (center), unit a, b, its constant Gauss frame; sphere: center, radius;
    // cylinder: center, radius, E = [e1, e2, e3] (row-major 3x3, columns the basis)
    double center[3] = {0.0, 0.0, 0.0};
    double radius = 1.0;
    double a[3] = {1.0, 0.0, 0.0}, b[3] = {0.0, 1.0, 0.0};
    double frame_R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    double E[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    double theta0[3] = {0.0, 0.0, 0.0};  // the constant components of theta and xi
    double xi0[2] = {0.0, 0.0};
    int n_theta = 3;  // 3 (point, hard) or 2 (soft)
    int n_xi = 0;     // 2 (point) or 0
    int col = 0;      // first column of the contact's variables in x
};

struct SpatialGraspConsts {
    SpatialTreeConsts tree;
    int n = 0;   // joints
    int nv = 0;  // variables: joints, then the contact variables
    int N = 0;   // contacts
    std::vector<SpatialContactConsts> contacts;
};

// The evaluation of one state, per contact i (row-major matrices):
//   J (N 6 x nv: the J~_i stacked), R_f (9), p_f (3), theta (3), xi (2), R_o (9), o_o (3), r (3);
// G_i^T follows from r_i.
struct SpatialGraspEval {
    std::vector<double> J, R_f, p_f, theta, xi, R_o, o_o, r;
    SpatialState state;
};

// Offsets of the fields in the flat output of spatial_grasp_output (doubles):
// J (6 N nv), R_f (9 N), p_f (3 N), theta (3 N), xi (2 N), R_o (9 N), o_o (3 N), r (3 N),
// G_T (36 N).
std::size_t spatial_grasp_output_size(const SpatialGraspConsts& c);
void spatial_grasp_output(const SpatialGraspConsts& c, const SpatialGraspEval& e, double* out);

// The closure residuals of dexik.kinematics.grasp.GraspModel.closure_residuals: row i - 1
// (i = 1 .. N - 1, 6 doubles) is the object pose through finger i minus the one through finger
// 0, [o_o,i - o_o,0 ; log(R_o,i R_o,0^T)] (the closure of section II-C: all rows zero).
void spatial_grasp_closure(const SpatialGraspConsts& c, const SpatialGraspEval& e, double* out);

// Evaluate the grasp at x into e. False (with `why`, the Python path's error or warning) where
// a chart is degenerate at xi (a sphere's pole: |c_u| < 1e-10) or T(theta) is near-singular
// (|cos theta2| < 1e-3: dexik.spatial.euler_xyz_rate_matrix warns there).
bool spatial_grasp_evaluate(const SpatialGraspConsts& c, const double* x, SpatialGraspEval& e,
                            std::string& why);

}  // namespace dexik
