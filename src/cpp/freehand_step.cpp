// The free-hand step (see freehand_step.hpp): task rows as dexik.tasks (frame.py, posture.py,
// joint_limit.py, rate_bounds.py, task.FunctionTask.rows), levels as dexik.solvers.hqp._assemble
// (active tasks in order, rows scaled by sqrt(weight), inequality rows with a finite bound to
// the cascade), reports as dexik.solvers.hqp._report and dexik.solvers.result.step_status.
#include "freehand_step.hpp"

#include <algorithm>
#include <cmath>
#include <chrono>
#include <limits>

namespace dexik {
namespace {

const double kInf = std::numeric_limits<double>::infinity();
const double kPi = 3.14159265358979323846;

int total_rows(const FhStepConsts& c, const std::vector<int>& level, bool inequalities) {
    int m = 0;
    for (int t : level) {
        const FhTask& task = c.tasks[t];
        const bool ineq = task.kind == kRateBounds || task.bound;
        if (ineq == inequalities) m += task.dim;
    }
    return m;
}

}  // namespace

void rotation_log(const double* R, double* w) {
    // dexik.spatial.rotation_log / rotation_angle, branch for branch
    const double tr = R[0] + R[4] + R[8];
    const double cos_a = std::min(1.0, std::max(-1.0, 0.5 * (tr - 1.0)));
    const double v0 = R[7] - R[5], v1 = R[2] - R[6], v2 = R[3] - R[1];
    const double c = 0.5 * (tr - 1.0);
    const double s = 0.5 * std::sqrt(v0 * v0 + v1 * v1 + v2 * v2);
    const double angle = std::atan2(s, c);
    if (angle < 1e-6) {
        const double f = 0.5 * (1.0 + angle * angle / 6.0);
        w[0] = f * v0;
        w[1] = f * v1;
        w[2] = f * v2;
        return;
    }
    if (kPi - angle < 0.1) {
        double B[9];
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                B[3 * i + j] =
                    (0.5 * (R[3 * i + j] + R[3 * j + i]) - (i == j ? cos_a : 0.0)) / (1.0 - cos_a);
        int k = 0;
        for (int i = 1; i < 3; ++i)
            if (B[4 * i] > B[4 * k]) k = i;
        const double d = std::sqrt(std::max(B[4 * k], 1e-300));
        double a[3] = {B[k] / d, B[3 + k] / d, B[6 + k] / d};
        if (a[0] * v0 + a[1] * v1 + a[2] * v2 < 0.0)
            for (double& e : a) e = -e;
        const double nrm = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        for (int i = 0; i < 3; ++i) w[i] = angle * a[i] / nrm;
        return;
    }
    const double f = angle / (2.0 * std::sin(angle));
    w[0] = f * v0;
    w[1] = f * v1;
    w[2] = f * v2;
}

// ---------------------------------------------------------------------------------------------
// The cascade's shortcut pass (FhFast). hqp_cascade (cascade.cpp) on a step where no level needs
// a QP: damping 0 with the Householder levels, every level's equality rows factored by the
// Householder path (A_k Z of full rank with margin), every unconstrained step within the level's
// own and the frozen inequality rows, no pinned row (l == u). Its answer is then the sequence of
// the levels' unconstrained steps, which this pass computes with the same operations in the same
// order (the same answer to the last bit; tests/solvers/test_freehand_compiled.py holds it to
// that) on buffers kept between steps, and certifies as hqp_cascade does (held rows keep their
// values, frozen rows stay in their bands). Any other step (a QP, a rank-deficient level, a
// pinned row, a non-finite or uncertified answer) returns false: fh_step then runs hqp_cascade
// from the start.

bool FhFast::factor(const double* M, int m_, int r_, double thr, double fro_a) {
    m = m_;
    r = r_;
    wide = m <= r;
    k = wide ? m : r;
    len = wide ? r : m;
    // F: the k vectors factored, as rows (the rows of M when wide, its columns otherwise)
    F.assign(static_cast<std::size_t>(k) * len, 0.0);
    for (int i = 0; i < m; ++i)
        for (int j = 0; j < r; ++j) {
            const double a = M[static_cast<std::size_t>(i) * r + j];
            if (wide)
                F[static_cast<std::size_t>(i) * len + j] = a;
            else
                F[static_cast<std::size_t>(j) * len + i] = a;
        }
    V.assign(static_cast<std::size_t>(k) * len, 0.0);
    for (int j = 0; j < k; ++j) {
        double* fj = F.data() + static_cast<std::size_t>(j) * len;
        double nrm = 0.0;
        for (int i = j; i < len; ++i) nrm += fj[i] * fj[i];
        nrm = std::sqrt(nrm);
        if (!(nrm > 0.0)) return false;
        double* v = V.data() + static_cast<std::size_t>(j) * len;
        const double alpha = fj[j] > 0 ? -nrm : nrm;
        for (int i = j; i < len; ++i) v[i] = fj[i];
        v[j] -= alpha;
        const double vn = std::sqrt(dot(v + j, v + j, len - j));
        for (int i = j; i < len; ++i) v[i] /= vn;
        for (int col = j; col < k; ++col) {
            double* fc = F.data() + static_cast<std::size_t>(col) * len;
            const double s = 2.0 * dot(v + j, fc + j, len - j);
            for (int i = j; i < len; ++i) fc[i] -= s * v[i];
        }
    }
    // R^-1 by back substitution, each entry's sum in HhLevel's order; the rows from the last
    // up, the columns of a row independent of one another (HhLevel runs column by column: the
    // same operations per entry, here without the serial dependency between entries)
    Rinv.assign(static_cast<std::size_t>(k) * k, 0.0);
    for (int i = k - 1; i >= 0; --i) {
        const double d = F[static_cast<std::size_t>(i) * len + i];
        double* ri = Rinv.data() + static_cast<std::size_t>(i) * k;
        for (int col = i; col < k; ++col) {
            double s = i == col ? 1.0 : 0.0;
            for (int t = i + 1; t <= col; ++t)
                s -= F[static_cast<std::size_t>(t) * len + i] * Rinv[static_cast<std::size_t>(t) * k + col];
            ri[col] = s / d;
        }
    }
    double sq = 0.0;  // ||R^-1||_F^2 summed in HhLevel's order (columns, each from the diagonal up)
    for (int col = 0; col < k; ++col)
        for (int i = col; i >= 0; --i) {
            const double e_ = Rinv[static_cast<std::size_t>(i) * k + col];
            sq += e_ * e_;
        }
    if (!(std::isfinite(sq) && sq > 0.0)) return false;
    const double lower = 1.0 / std::sqrt(sq);
    return lower > thr && lower > 1e-5 * fro_a;
}

void FhFast::reflect(int j, double* v_) const {
    const double* v = V.data() + static_cast<std::size_t>(j) * len;
    const double s = 2.0 * dot(v + j, v_ + j, len - j);
    if (s != 0.0)
        for (int i = j; i < len; ++i) v_[i] -= s * v[i];
}

namespace {

// C (ar x bc) = A (ar x ac) B (ac x bc), row-major, as dense.cpp's matmul (zero entries skipped)
void matmul_into(const double* A, int ar, int ac, const double* B, int bc, std::vector<double>& C) {
    C.assign(static_cast<std::size_t>(ar) * bc, 0.0);
    for (int i = 0; i < ar; ++i) {
        double* c = C.data() + static_cast<std::size_t>(i) * bc;
        const double* a = A + static_cast<std::size_t>(i) * ac;
        for (int k = 0; k < ac; ++k) {
            const double aik = a[k];
            if (aik == 0.0) continue;
            const double* b = B + static_cast<std::size_t>(k) * bc;
            for (int j = 0; j < bc; ++j) c[j] += aik * b[j];
        }
    }
}

// ||a||_1 in four partial sums (the certificate's slack)
double l1_of(const double* a, int n) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        s0 += std::fabs(a[j]);
        s1 += std::fabs(a[j + 1]);
        s2 += std::fabs(a[j + 2]);
        s3 += std::fabs(a[j + 3]);
    }
    for (; j < n; ++j) s0 += std::fabs(a[j]);
    return (s0 + s1) + (s2 + s3);
}

}  // namespace

bool fh_fast_cascade(const std::vector<LevelData>& levels, int n, const CascadeOptions& opt,
                     FhFast& f, CascadeResult& res, const std::vector<std::vector<int>>* a_unit,
                     const std::vector<std::vector<int>>* c_unit) {
    // a row with one nonzero a_j (unit column j): its products with v are a_j v_j, which the
    // dense products equal exactly (the other terms are zeros)
    auto unit_of = [](const std::vector<std::vector<int>>* u, std::size_t k, int i) {
        return u != nullptr ? (*u)[k][i] : -1;
    };
    auto row_dot = [n](const double* a, int j, const double* v) {
        return j >= 0 ? a[j] * v[j] : dot(a, v, n);
    };
    if (!opt.householder_levels || opt.damping != 0.0 || !opt.unconstrained_first) return false;
    std::vector<double>& x = f.x;
    std::vector<double>& Z = f.Z;
    x.assign(n, 0.0);
    Z.assign(static_cast<std::size_t>(n) * n, 0.0);
    for (int i = 0; i < n; ++i) Z[static_cast<std::size_t>(i) * n + i] = 1.0;
    f.zcols = n;
    f.z_eye = true;
    f.fr_row.clear();
    f.fr_unit.clear();
    f.fr_lo.clear();
    f.fr_hi.clear();
    f.fr_beta.clear();
    f.held_row.clear();
    f.held_unit.clear();
    f.held_val.clear();
    res.ranks.clear();
    res.qp_count = res.shortcuts = res.qp_iterations = 0;
    res.reason.clear();
    auto gdot = [&](int i, const double* v) {
        const int j = f.fr_unit[i];
        return j >= 0 ? f.fr_row[i][j] * v[j] : dot(f.fr_row[i], v, n);
    };
    auto freeze = [&](const double* c, double l, double u, int unit) {
        if (unit < 0) {
            int nz = 0, last = -1;
            for (int j = 0; j < n; ++j)
                if (c[j] != 0.0) {
                    ++nz;
                    last = j;
                }
            unit = nz == 1 ? last : -1;
        }
        f.fr_row.push_back(c);
        f.fr_unit.push_back(unit);
        const double cx = gdot(static_cast<int>(f.fr_row.size()) - 1, x.data());
        const double w_lo = std::max(0.0, l - cx), w_hi = std::max(0.0, cx - u);
        const double b = opt.band * (1.0 + std::fabs(cx));
        f.fr_lo.push_back(l - w_lo - b);
        f.fr_hi.push_back(u + w_hi + b);
        f.fr_beta.push_back(b);
    };
    // whether x + step meets the frozen rows and the level's own (lev may be null)
    auto feasible = [&](const std::vector<double>& step, const LevelData* lev, std::size_t k) {
        const int mf = static_cast<int>(f.fr_row.size());
        for (int i = 0; i < mf; ++i) {
            const double gx = gdot(i, x.data());
            const double lo = std::min(f.fr_lo[i] - gx, -f.fr_beta[i]);
            const double hi = std::max(f.fr_hi[i] - gx, f.fr_beta[i]);
            const double gs = gdot(i, step.data());
            if (!(lo <= gs && gs <= hi)) return false;
        }
        if (lev != nullptr && lev->C.rows) {
            f.xn.resize(n);
            for (int j = 0; j < n; ++j) f.xn[j] = x[j] + step[j];
            for (int i = 0; i < lev->C.rows; ++i) {
                const double cx = row_dot(lev->C.row(i), unit_of(c_unit, k, i), f.xn.data());
                if (!(lev->l[i] <= cx && cx <= lev->u[i])) return false;
            }
        }
        return true;
    };
    std::vector<double>& step = f.step;
    for (std::size_t k = 0; k < levels.size(); ++k) {
        const LevelData& lev = levels[k];
        const int r = f.zcols;
        const int me = lev.A.rows, mi = lev.C.rows;
        if (r == 0) {
            res.ranks.push_back(0);
            for (int i = 0; i < mi; ++i)
                freeze(lev.C.row(i), lev.l[i], lev.u[i], unit_of(c_unit, k, i));
            continue;
        }
        int rho = 0;
        if (me) {
            double fs = 0.0;  // ||A||_F^2 row by row (a unit row: a_j^2, its dot product exactly)
            for (int i = 0; i < me; ++i) {
                const int j = unit_of(a_unit, k, i);
                const double* a = lev.A.row(i);
                fs += j >= 0 ? a[j] * a[j] : dot(a, a, n);
            }
            const double fa = std::sqrt(fs);
            const double* M = lev.A.a.data();
            if (!f.z_eye) {
                // M = A Z (a unit row: a_j times row j of Z, the product's only term)
                f.M.assign(static_cast<std::size_t>(me) * r, 0.0);
                for (int i = 0; i < me; ++i) {
                    const int j = unit_of(a_unit, k, i);
                    double* mrow = f.M.data() + static_cast<std::size_t>(i) * r;
                    if (j >= 0) {
                        const double a = lev.A.row(i)[j];
                        const double* zr = Z.data() + static_cast<std::size_t>(j) * r;
                        for (int c2 = 0; c2 < r; ++c2) mrow[c2] = a * zr[c2];
                    } else {
                        matmul_into(lev.A.row(i), 1, n, Z.data(), r, f.Mrow);
                        std::copy(f.Mrow.begin(), f.Mrow.end(), mrow);
                    }
                }
                M = f.M.data();
            }
            if (!f.factor(M, me, r, std::max(opt.rank_tol * fa, 1e-300), fa)) return false;
            f.resid.resize(me);
            for (int i = 0; i < me; ++i)
                f.resid[i] = lev.b[i] - row_dot(lev.A.row(i), unit_of(a_unit, k, i), x.data());
            // c: the residual (wide), else (Q^T resid)[:r]
            f.c.assign(f.resid.begin(), f.resid.end());
            if (!f.wide) {
                for (int j = 0; j < f.k; ++j) f.reflect(j, f.c.data());
                f.c.resize(r);
            }
            rho = f.k;
        }
        res.ranks.push_back(rho);
        if (rho == 0 && mi == 0) continue;
        step.assign(n, 0.0);
        if (me) {
            // u = W [c; 0]
            std::vector<double>& u = f.u;
            u.assign(r, 0.0);
            const int kk = f.k;
            if (!f.wide) {
                for (int i = 0; i < kk; ++i)
                    u[i] = dot(f.Rinv.data() + static_cast<std::size_t>(i) * kk + i, f.c.data() + i, kk - i);
            } else {
                for (int i = 0; i < kk; ++i) {
                    double s = 0.0;
                    for (int t = 0; t <= i; ++t) s += f.Rinv[static_cast<std::size_t>(t) * kk + i] * f.c[t];
                    u[i] = s;
                }
                for (int j = kk - 1; j >= 0; --j) f.reflect(j, u.data());
            }
            if (f.z_eye)
                std::copy(u.begin(), u.end(), step.begin());
            else
                for (int i = 0; i < n; ++i) step[i] = dot(Z.data() + static_cast<std::size_t>(i) * r, u.data(), r);
        }
        const bool any_frozen = !f.fr_row.empty();
        if (mi == 0 && !any_frozen) {
            for (int i = 0; i < n; ++i) x[i] += step[i];
        } else if (feasible(step, &lev, k)) {
            for (int i = 0; i < n; ++i) x[i] += step[i];
            ++res.shortcuts;
        } else {
            return false;  // the level needs its QP
        }
        if (me) {
            // Z <- Z Q_2 (Q_2: r x q, the null-space basis of A_k Z; q = 0 when tall)
            const int q = f.wide ? r - f.m : 0;
            std::vector<double>& N = f.N;
            N.assign(static_cast<std::size_t>(r) * q, 0.0);
            f.e.resize(r);
            for (int cc = 0; cc < q; ++cc) {
                std::fill(f.e.begin(), f.e.end(), 0.0);
                f.e[f.m + cc] = 1.0;
                for (int j = f.k - 1; j >= 0; --j) f.reflect(j, f.e.data());
                for (int i = 0; i < r; ++i) N[static_cast<std::size_t>(i) * q + cc] = f.e[i];
            }
            if (f.z_eye) {
                Z.swap(N);
            } else {
                matmul_into(Z.data(), n, r, N.data(), q, f.Znew);
                Z.swap(f.Znew);
            }
            f.zcols = q;
            f.z_eye = false;
        }
        for (int i = 0; i < me; ++i) {
            const int j = unit_of(a_unit, k, i);
            f.held_row.push_back(lev.A.row(i));
            f.held_unit.push_back(j);
            f.held_val.push_back(row_dot(lev.A.row(i), j, x.data()));
        }
        for (int i = 0; i < mi; ++i)
            if (lev.l[i] == lev.u[i] && std::isfinite(lev.l[i])) return false;  // a pinned row
        for (int i = 0; i < mi; ++i) freeze(lev.C.row(i), lev.l[i], lev.u[i], unit_of(c_unit, k, i));
    }
    if (opt.min_norm && f.zcols) {
        const int r = f.zcols;
        std::vector<double>& ztx = f.ztx;
        ztx.assign(r, 0.0);
        for (int j = 0; j < r; ++j)
            for (int i = 0; i < n; ++i) ztx[j] += Z[static_cast<std::size_t>(i) * r + j] * x[i];
        step.assign(n, 0.0);
        for (int i = 0; i < n; ++i) step[i] = -dot(Z.data() + static_cast<std::size_t>(i) * r, ztx.data(), r);
        if (f.fr_row.empty()) {
            for (int i = 0; i < n; ++i) x[i] += step[i];
        } else if (feasible(step, nullptr, 0)) {
            for (int i = 0; i < n; ++i) x[i] += step[i];
            ++res.shortcuts;
        } else {
            return false;
        }
    }
    for (double v : x)
        if (!std::isfinite(v)) return false;
    // the certificate of hqp_cascade
    double xmax = 0.0;
    for (double v : x) xmax = std::max(xmax, std::fabs(v));
    auto l1 = [n](const double* a) { return l1_of(a, n); };
    for (std::size_t i = 0; i < f.held_row.size(); ++i) {
        const int j = f.held_unit[i];
        const double ax = row_dot(f.held_row[i], j, x.data());
        const double norm1 = j >= 0 ? std::fabs(f.held_row[i][j]) : l1(f.held_row[i]);
        const double slack = opt.tolerance * (1.0 + std::fabs(f.held_val[i]) + norm1 * xmax);
        if (!(std::fabs(ax - f.held_val[i]) <= slack)) return false;
    }
    for (std::size_t i = 0; i < f.fr_row.size(); ++i) {
        const double gx = gdot(static_cast<int>(i), x.data());
        const int j = f.fr_unit[i];  // one nonzero: its magnitude is the sum
        const double norm1 = j >= 0 ? std::fabs(f.fr_row[i][j]) : l1(f.fr_row[i]);
        const double slack = opt.tolerance * (1.0 + norm1 * xmax);
        if (!(gx >= f.fr_lo[i] - slack && gx <= f.fr_hi[i] + slack)) return false;
    }
    res.x.assign(x.begin(), x.end());
    res.ok = true;
    return true;
}

std::size_t fh_out_size(const FhStepConsts& c) {
    return static_cast<std::size_t>(c.n) + 2 * c.levels.size();
}

std::size_t fh_iout_size(const FhStepConsts& c) {
    std::size_t s = 4 + 3 * c.levels.size();
    for (const auto& level : c.levels)
        s += 2 * total_rows(c, level, true) + total_rows(c, level, false);
    return s;
}

int fh_step(const FhStepConsts& c, const double* x, double dt, FhScratch& scratch, double* out,
            std::int64_t* iout, std::string& reason) {
    std::vector<LevelData>& work = scratch.work;
    SpatialState& state = scratch.state;
    const int n = c.n;
    const int L = static_cast<int>(c.levels.size());
    const int nfr = c.has_tree ? c.tree.n_frames : 0;
    const auto t_start = std::chrono::steady_clock::now();
    if (c.has_tree) spatial_forward(c.tree, x, state);
    std::vector<double>& Jf = scratch.Jf;
    Jf.resize(static_cast<std::size_t>(nfr) * 6 * n);
    std::vector<char>& have = scratch.have;
    have.assign(nfr, 0);
    auto frame_J = [&](int f) -> const double* {
        double* J = Jf.data() + static_cast<std::size_t>(f) * 6 * n;
        if (!have[f]) {
            spatial_frame_jacobian(c.tree, state, f, J);
            have[f] = 1;
        }
        return J;
    };
    work.resize(L);
    // per level: positions of the bounded inequality rows among the level's inequality rows and
    // among all its rows, and the positions of its equality rows
    auto& in_idx = scratch.in_idx;
    auto& in_pos = scratch.in_pos;
    auto& eq_pos = scratch.eq_pos;
    // per level: the one nonzero column of each equality and inequality row (selection and
    // rate-bound rows), -1 for the others
    auto& a_unit = scratch.a_unit;
    auto& c_unit = scratch.c_unit;
    in_idx.resize(L);
    in_pos.resize(L);
    eq_pos.resize(L);
    a_unit.resize(L);
    c_unit.resize(L);
    for (int k = 0; k < L; ++k) {
        in_idx[k].clear();
        in_pos[k].clear();
        eq_pos[k].clear();
        a_unit[k].clear();
        c_unit[k].clear();
    }
    std::vector<double>& g = scratch.g;
    std::vector<double>& J = scratch.J;
    bool finite = true;
    for (int k = 0; k < L; ++k) {
        LevelData& lev = work[k];
        lev.A.rows = lev.C.rows = 0;
        lev.A.cols = lev.C.cols = n;
        lev.A.a.clear();
        lev.C.a.clear();
        lev.b.clear();
        lev.l.clear();
        lev.u.clear();
        int row = 0, irow = 0;
        for (int t : c.levels[k]) {
            const FhTask& task = c.tasks[t];
            const int m = task.dim;
            if (task.kind == kRateBounds) {
                for (int i = 0; i < m; ++i, ++irow, ++row) {
                    const double lo = task.sw * task.rb_lo[i], hi = task.sw * task.rb_hi[i];
                    if (std::isnan(lo) || std::isnan(hi)) finite = false;
                    if (!(std::isfinite(lo) || std::isfinite(hi))) continue;
                    const std::size_t o = lev.C.a.size();
                    lev.C.a.resize(o + n, 0.0);
                    lev.C.a[o + i] = task.sw;
                    c_unit[k].push_back(i);
                    lev.l.push_back(lo);
                    lev.u.push_back(hi);
                    ++lev.C.rows;
                    in_idx[k].push_back(irow);
                    in_pos[k].push_back(row);
                }
                continue;
            }
            // g(x) and J_g (m x n)
            // (selection tasks: J = S, written directly as rows below)
            const bool sel = task.kind == kSelection;
            g.assign(m, 0.0);
            if (sel) {
                for (int i = 0; i < m; ++i) g[i] = x[task.idx[i]];
            } else {
                J.assign(static_cast<std::size_t>(m) * n, 0.0);
                const Pose& P = state.frame[task.frame];
                const double* J6 = frame_J(task.frame);
                if (task.kind == kFramePosition) {
                    for (int i = 0; i < m; ++i) {
                        g[i] = P.p[i];
                        std::copy(J6 + i * n, J6 + (i + 1) * n, J.begin() + i * n);
                    }
                } else if (task.planar) {
                    const double phi = std::atan2(P.R[3], P.R[0]);
                    const double e = std::remainder(task.ref[0] - phi, 2 * kPi);
                    g[0] = -e;
                    std::copy(J6 + 5 * n, J6 + 6 * n, J.begin());
                } else {
                    // g = -log(R_d R^T)
                    const double* Rd = task.ref.data();
                    double M[9], w[3];
                    for (int i = 0; i < 3; ++i)
                        for (int j = 0; j < 3; ++j)
                            M[3 * i + j] = Rd[3 * i] * P.R[3 * j] + Rd[3 * i + 1] * P.R[3 * j + 1] +
                                           Rd[3 * i + 2] * P.R[3 * j + 2];
                    rotation_log(M, w);
                    for (int i = 0; i < 3; ++i) {
                        g[i] = -w[i];
                        std::copy(J6 + (3 + i) * n, J6 + (4 + i) * n, J.begin() + i * n);
                    }
                }
            }
            if (!sel)
                for (double e : J)
                    if (!std::isfinite(e)) finite = false;
            // row i of sqrt(w) J_g into dst (n entries)
            auto write_row = [&](int i, double* dst) {
                if (sel) {
                    std::fill(dst, dst + n, 0.0);
                    dst[task.idx[i]] = task.sw;
                } else {
                    for (int j = 0; j < n; ++j) dst[j] = task.sw * J[i * n + j];
                }
            };
            if (task.bound) {
                for (int i = 0; i < m; ++i, ++irow, ++row) {
                    const double lo = std::isinf(task.lower) ? -kInf
                                                             : task.gamma * (task.lower - g[i]) / dt;
                    const double hi = std::isinf(task.upper) ? kInf
                                                             : task.gamma * (task.upper - g[i]) / dt;
                    const double sl = task.sw * lo, su = task.sw * hi;
                    if (std::isnan(sl) || std::isnan(su)) finite = false;
                    if (!(std::isfinite(sl) || std::isfinite(su))) continue;
                    const std::size_t o = lev.C.a.size();
                    lev.C.a.resize(o + n);
                    write_row(i, lev.C.a.data() + o);
                    c_unit[k].push_back(sel ? static_cast<int>(task.idx[i]) : -1);
                    lev.l.push_back(sl);
                    lev.u.push_back(su);
                    ++lev.C.rows;
                    in_idx[k].push_back(irow);
                    in_pos[k].push_back(row);
                }
                continue;
            }
            if (!(task.gain > 0.0)) continue;  // inactive: no rows, not in the report
            const bool broadcast = task.kind != kFrameOrientation && task.ref.size() == 1;
            for (int i = 0; i < m; ++i, ++row) {
                const double ref = task.kind == kFrameOrientation ? 0.0 : task.ref[broadcast ? 0 : i];
                const double target = task.sw * (task.gain * (ref - g[i]));
                if (!std::isfinite(target)) finite = false;
                const std::size_t o = lev.A.a.size();
                lev.A.a.resize(o + n);
                write_row(i, lev.A.a.data() + o);
                a_unit[k].push_back(sel ? static_cast<int>(task.idx[i]) : -1);
                lev.b.push_back(target);
                ++lev.A.rows;
                eq_pos[k].push_back(row);
            }
        }
    }
    if (!finite) return 1;
    const auto t_rows = std::chrono::steady_clock::now();
    scratch.build_seconds = std::chrono::duration<double>(t_rows - t_start).count();
    CascadeResult& res = scratch.res;
    scratch.last_fast =
        scratch.use_fast && fh_fast_cascade(work, n, c.opt, scratch.fast, res, &a_unit, &c_unit);
    if (!scratch.last_fast) {
        res = hqp_cascade(work, n, c.opt);
        if (!res.ok) {
            reason = res.reason;
            return 2;
        }
    }
    const double tol = c.tolerance;
    std::copy(res.x.begin(), res.x.end(), out);
    double* lev_out = out + n;
    std::int64_t* counts = iout;
    std::int64_t* ranks = counts + 4;
    std::int64_t* nrows = ranks + L;
    std::int64_t* io = nrows + 2 * L;
    bool unmet = false, hard = false;
    std::vector<int>& relaxed = scratch.relaxed;
    std::vector<int>& active = scratch.active;
    for (int k = 0; k < L; ++k) {
        const LevelData& lev = work[k];
        relaxed.clear();
        active.clear();
        double sq = 0.0;
        for (int i = 0; i < lev.A.rows; ++i) {
            const int j = a_unit[k][i];
            const double ax = j >= 0 ? lev.A.row(i)[j] * res.x[j] : dot(lev.A.row(i), res.x.data(), n);
            const double r = ax - lev.b[i];
            sq += r * r;
        }
        const double eq_res = std::sqrt(sq);
        if (eq_res > tol)
            for (int i = 0; i < lev.A.rows; ++i) {
                const double r = dot(lev.A.row(i), res.x.data(), n) - lev.b[i];
                if (std::fabs(r) > tol * (1.0 + std::fabs(lev.b[i]))) relaxed.push_back(eq_pos[k][i]);
            }
        double vq = 0.0;
        bool ineq_relaxed = false;
        for (int i = 0; i < lev.C.rows; ++i) {
            const int j = c_unit[k][i];
            const double cx = j >= 0 ? lev.C.row(i)[j] * res.x[j] : dot(lev.C.row(i), res.x.data(), n);
            const double lo = lev.l[i], hi = lev.u[i];
            const double band = tol * (1.0 + std::fabs(cx));
            const double w = cx < lo ? lo - cx : (cx > hi ? cx - hi : 0.0);
            if (w > 0.0) {
                vq += w * w;
                if (w > band) {
                    relaxed.push_back(in_pos[k][i]);
                    ineq_relaxed = true;
                }
            }
            if (cx <= lo + band || cx >= hi - band) active.push_back(in_idx[k][i]);
        }
        std::sort(relaxed.begin(), relaxed.end());
        lev_out[2 * k] = eq_res;
        lev_out[2 * k + 1] = std::sqrt(vq);
        ranks[k] = k < static_cast<int>(res.ranks.size()) ? res.ranks[k] : 0;
        nrows[2 * k] = static_cast<std::int64_t>(active.size());
        nrows[2 * k + 1] = static_cast<std::int64_t>(relaxed.size());
        for (int i : active) *io++ = i;
        for (int i : relaxed) *io++ = i;
        if (!relaxed.empty()) unmet = true;
        if (ineq_relaxed) hard = true;
    }
    counts[0] = res.qp_count;
    counts[1] = res.shortcuts;
    counts[2] = res.qp_iterations;
    counts[3] = hard ? 2 : (unmet ? 1 : 0);
    scratch.solve_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_rows).count();
    return 0;
}

}  // namespace dexik
