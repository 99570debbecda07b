// The free-hand control step in one call (dexik.solvers.freehand_compiled): the spatial tree's
// kinematics (spatial.hpp), the rows of the built-in free-hand tasks (frame position and
// orientation, posture and joint limits in track or bound mode, rate bounds), the HQP cascade
// (cascade.hpp; a step without a QP by the cascade's shortcut pass, fh_fast_cascade) and the
// per-level reports of dexik.solvers.hqp (residuals, active and relaxed rows, the step status).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cascade.hpp"
#include "spatial.hpp"

namespace dexik {

enum FhKind : int { kFramePosition = 0, kFrameOrientation = 1, kSelection = 2, kRateBounds = 3 };

struct FhTask {
    int kind = kSelection;
    bool bound = false;  // FunctionTask mode "bound" (else "track")
    int frame = -1;      // frame tasks: the frame's index in the tree
    int dim = 0;         // rows
    bool planar = false;  // frame tasks: planar rows (x, y / the angle about z)
    std::vector<std::int64_t> idx;  // selection tasks: the variables selected
    double gain = 1.0;  // track: the constant gain k (k == 0: inactive, no rows)
    double sw = 1.0;    // sqrt(weight)
    double lower = 0.0, upper = 0.0, gamma = 0.5;  // bound: scalar limits (+-inf when absent)
    std::vector<double> ref;  // track: reference (dim values, or 1 broadcast); orientation:
                              // the target rotation (9, row-major) or angle (1)
    std::vector<double> rb_lo, rb_hi;  // rate bounds: the constant bounds (n each)
};

struct FhStepConsts {
    SpatialTreeConsts tree;
    bool has_tree = false;  // false: no frame task (the kinematics are not evaluated)
    int n = 0;
    std::vector<FhTask> tasks;
    std::vector<std::vector<int>> levels;  // task indices per level, in task order
    CascadeOptions opt;
    double tolerance = 1e-8;  // of the reports (the backend preset's)
};

// The cascade's shortcut pass of fh_step (freehand_step.cpp): hqp_cascade's answer on a step
// where no level needs a QP, with the same operations, on buffers kept between calls.
struct FhFast {
    // one level's Householder factors (cascade.cpp's HhLevel on flat row-major buffers)
    bool wide = true;
    int m = 0, r = 0, k = 0, len = 0;
    std::vector<double> F, V, Rinv;
    bool factor(const double* M, int m, int r, double thr, double fro_a);
    void reflect(int j, double* e) const;
    // the pass: x, the null-space basis Z (n x zcols), work vectors
    std::vector<double> x, Z, Znew, M, Mrow, resid, c, u, step, xn, ztx, N, e;
    int zcols = 0;
    bool z_eye = true;
    // frozen inequality rows (pointers into the levels' C), their one nonzero column or -1
    std::vector<const double*> fr_row;
    std::vector<int> fr_unit;
    std::vector<double> fr_lo, fr_hi, fr_beta;
    // rows held by the solved levels and their values
    std::vector<const double*> held_row;
    std::vector<int> held_unit;
    std::vector<double> held_val;
};

// Buffers of fh_step kept between calls (no allocation once they have grown).
struct FhScratch {
    std::vector<LevelData> work;
    SpatialState state;
    std::vector<double> Jf, g, J;
    std::vector<char> have;
    std::vector<std::vector<int>> in_idx, in_pos, eq_pos;
    std::vector<std::vector<int>> a_unit, c_unit;  // per level: each row's one nonzero column, or -1
    std::vector<int> relaxed, active;
    FhFast fast;
    CascadeResult res;
    bool use_fast = true;  // false: every step by hqp_cascade (the tests' reference)
    bool last_fast = false;  // whether the last step's cascade was the shortcut pass
    // the last step's times (s): kinematics and rows; the cascade and the reports
    double build_seconds = 0.0, solve_seconds = 0.0;
};

// hqp_cascade's answer on a step where no level needs a QP (every level factored by the
// Householder path, every unconstrained step feasible, no pinned row), computed with the same
// operations on f's buffers and certified as hqp_cascade certifies; false on any other step
// (then res is unspecified and the caller runs hqp_cascade). a_unit, c_unit (may be null): per
// level, the one nonzero column of each equality / inequality row, or -1 (a dense row).
bool fh_fast_cascade(const std::vector<LevelData>& levels, int n, const CascadeOptions& opt,
                     FhFast& f, CascadeResult& res,
                     const std::vector<std::vector<int>>* a_unit = nullptr,
                     const std::vector<std::vector<int>>* c_unit = nullptr);

// Sizes of the output buffers of fh_step.
std::size_t fh_out_size(const FhStepConsts& c);
std::size_t fh_iout_size(const FhStepConsts& c);

// One step at x with step dt. out (fh_out_size doubles): the velocity (n), then per level the
// equality residual and the inequality violation (2 L); iout (fh_iout_size): the QP count, the
// shortcuts, the QP iterations, the status (0 ok, 1 compromise, 2 relaxed), the ranks (L), per
// level the number of active and of relaxed rows (2 L), then per level its active rows and its
// relaxed rows. Returns 0 when the step is solved and certified, 1 when a row is not finite (the
// caller's Python path raises the error naming the task), 2 when the cascade declined (reason
// in `reason`).
int fh_step(const FhStepConsts& c, const double* x, double dt, FhScratch& scratch, double* out,
            std::int64_t* iout, std::string& reason);

// The SO(3) logarithm of dexik.spatial.rotation_log (row-major R).
void rotation_log(const double* R, double* w);

}  // namespace dexik
