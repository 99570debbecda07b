// The HQP lexicographic cascade of dexik.solvers.hqp (same problem, same slacks, bands and frozen
// rows; see that module's docstring) and the CLIK augmented projection of eq. (13).
#pragma once

#include <string>
#include <vector>

#include "dense.hpp"

namespace dexik {

// One level's rows, already scaled by sqrt(weight): equalities A x = b, inequalities
// l <= C x <= u (only rows with a finite bound: the caller drops the others).
struct LevelData {
    Mat A;
    Vec b;
    Mat C;
    Vec l;
    Vec u;
};

struct CascadeOptions {
    double damping = 0.0;
    double rank_tol = 1e-9;
    double band = 1e-11;
    double tolerance = 1e-8;
    bool min_norm = true;
    bool unconstrained_first = true;
    // a level's equalities by a Householder LQ/QR instead of the SVD when A_k Z has full rank
    // with a certified margin (see HhLevel in cascade.cpp); damping 0 only. On by default (the
    // fused step, CompiledHqpSolver): the 12 x 20 main level of bar_hqp by the Jacobi SVD was
    // half of the cascade (25 of 50 us a step), by Householder 4 us
    bool householder_levels = true;
};

struct CascadeResult {
    Vec x;
    std::vector<int> ranks;
    int qp_count = 0;
    int shortcuts = 0;
    int qp_iterations = 0;
    bool ok = false;
    std::string reason;
};

CascadeResult hqp_cascade(const std::vector<LevelData>& levels, int n, const CascadeOptions& opt);

struct ClikLevel {
    Mat A;
    Vec target;
    double alpha = 1.0;
};

struct ClikResult {
    Vec y;
    std::vector<int> ranks;
};

// y = X_1 v_1 + N_1 X_2 v_2 + N_12 X_3 v_3 + ... with X_k = A_k^+ (rank cutoff rcond * s_max),
// N_1..k = N_1..k-1 - alpha_k P_k, P_k the projector onto the rows of A_k N_1..k-1 (rank cutoff
// rcond * ||A_k||_F); ClikSolver(inverse="pinv", priority="augmented").
ClikResult clik_augmented(const std::vector<ClikLevel>& levels, int n, double rcond);

}  // namespace dexik
