// Primal active-set method (Nocedal & Wright, Numerical Optimization, ch. 16.5) for the level
// QPs of the cascade, written for this project.
//
// Working set W (rows held at one bound). Each iteration solves the equality-constrained
// subproblem in the null space Z of A_W: with g = h v + f and D = diag(sqrt(h)), the step
// p = Z u minimizes 1/2 ||D Z u||^2 + g^T Z u, a least-squares problem
// min ||D Z u + w|| (w = g / sqrt(h), zero on flat coordinates) solved by a rank-revealing
// column-pivoted QR. p = 0: the multipliers of A_W^T lam = -g decide (optimal, or drop the row
// of the most wrong sign); else step to the first blocking row and add it. The final point is
// accepted only if the KKT conditions hold (stationarity, primal feasibility, multiplier signs).
#include "qp.hpp"

#include <algorithm>
#include <cmath>

namespace dexik {
namespace {

// Storage the active-set iterations reuse (one per thread: the binding releases the GIL), so
// that an iteration allocates nothing once the shapes have been seen. The arithmetic is the
// allocating version's, operation for operation (the answers are bitwise the same).
struct Work {
    Mat X;                    // the QR of the working rows: nv x w, then R
    std::vector<Vec> refl;    // reflectors (length nv each; the first nrefl in use)
    int nrefl = 0;
    Mat Z, DZ;                // null-space basis and D Z
    Vec e;                    // a column of Q
    // lsq_pivoted
    std::vector<int> perm;
    Vec cn, hv, z, u;
    std::vector<Vec> right;
    // solve_qp: the scaled rows and the iteration state
    Mat A;
    Vec lo, hi, scale, sq, w, v, lamW, lam, r;
    std::vector<int> keep, W, side;
};

Work& work() {
    thread_local Work w;
    return w;
}

// v <- a vector of length n, all zero (its storage kept)
void zeros(Vec& v, int n) { v.assign(static_cast<std::size_t>(n), 0.0); }

// M as an r x c matrix, its storage reused (entries left to the caller)
void shape(Mat& M, int r, int c) {
    M.rows = r;
    M.cols = c;
    M.a.resize(static_cast<std::size_t>(r) * c);
}

// QR of the columns of Mt^T: we factor the matrix whose columns are the rows W of A (nv x w).
// wk.X holds R after the call, wk.refl[0..nrefl) the reflectors; Q^T applied on demand.
void qr_columns(const Mat& A, const std::vector<int>& W, int nv, Work& wk) {
    const int w = static_cast<int>(W.size());
    Mat& X = wk.X;
    shape(X, nv, w);
    for (int j = 0; j < w; ++j) {
        const double* col = A.row(W[j]);
        for (int i = 0; i < nv; ++i) X(i, j) = col[i];
    }
    const int steps = std::min(nv, w);
    if (static_cast<int>(wk.refl.size()) < steps) wk.refl.resize(steps);
    wk.nrefl = steps;
    for (int j = 0; j < steps; ++j) {
        double nrm = 0.0;
        for (int i = j; i < nv; ++i) nrm += X(i, j) * X(i, j);
        nrm = std::sqrt(nrm);
        Vec& v = wk.refl[j];
        zeros(v, nv);
        const double alpha = X(j, j) > 0 ? -nrm : nrm;
        for (int i = j; i < nv; ++i) v[i] = X(i, j);
        v[j] -= alpha;
        const double vn = std::sqrt(dot(v.data(), v.data(), nv));
        if (vn > 0.0) {
            for (double& e : v) e /= vn;
            for (int c = j; c < w; ++c) {
                double s = 0.0;
                for (int i = j; i < nv; ++i) s += v[i] * X(i, c);
                for (int i = j; i < nv; ++i) X(i, c) -= 2.0 * s * v[i];
            }
        }
    }
}

// e <- Q e  (Q = H_0 H_1 ... H_{k-1})
void apply_q(const Work& wk, double* e, int nv) {
    for (int j = wk.nrefl - 1; j >= 0; --j) {
        const Vec& v = wk.refl[j];
        const double s = 2.0 * dot(v.data(), e, nv);
        if (s != 0.0)
            for (int i = 0; i < nv; ++i) e[i] -= s * v[i];
    }
}

// e <- Q^T e
void apply_qt(const Work& wk, double* e, int nv) {
    for (int j = 0; j < wk.nrefl; ++j) {
        const Vec& v = wk.refl[j];
        const double s = 2.0 * dot(v.data(), e, nv);
        if (s != 0.0)
            for (int i = 0; i < nv; ++i) e[i] -= s * v[i];
    }
}

// Minimum-norm solution of min ||M u + w|| (M: m x k) by column-pivoted Householder QR,
// rank cutoff max(rel * |R_00|, floor). The floor is the absolute scale below which a column is
// round-off of zero: a cutoff relative to |R_00| alone keeps a matrix that is all round-off
// (M = D Z where every column of Z lies in the flat coordinates up to 1e-16) at rank >= 1 and
// answers u ~ 1e17 (tests/solvers/data/fused_declined_cascades.npz). M and w are overwritten;
// the answer is wk.u.
void lsq_pivoted(Mat& M, Vec& w, double rel, double floor, Work& wk) {
    const int m = M.rows, k = M.cols;
    std::vector<int>& perm = wk.perm;
    perm.resize(k);
    for (int j = 0; j < k; ++j) perm[j] = j;
    Vec& cn = wk.cn;
    cn.resize(k);
    for (int j = 0; j < k; ++j) {
        double s = 0.0;
        for (int i = 0; i < m; ++i) s += M(i, j) * M(i, j);
        cn[j] = s;
    }
    const int steps = std::min(m, k);
    int rank = 0;
    double r00 = 0.0;
    Vec& v = wk.hv;
    for (int j = 0; j < steps; ++j) {
        int best = j;
        for (int c = j + 1; c < k; ++c)
            if (cn[c] > cn[best]) best = c;
        if (best != j) {
            for (int i = 0; i < m; ++i) std::swap(M(i, j), M(i, best));
            std::swap(cn[j], cn[best]);
            std::swap(perm[j], perm[best]);
        }
        double nrm = 0.0;
        for (int i = j; i < m; ++i) nrm += M(i, j) * M(i, j);
        nrm = std::sqrt(nrm);
        if (j == 0) r00 = nrm;
        if (nrm <= rel * r00 || nrm <= floor || nrm == 0.0) break;
        const double alpha = M(j, j) > 0 ? -nrm : nrm;
        zeros(v, m);
        for (int i = j; i < m; ++i) v[i] = M(i, j);
        v[j] -= alpha;
        const double vn = std::sqrt(dot(v.data(), v.data(), m));
        for (double& e : v) e /= vn;
        for (int c = j; c < k; ++c) {
            double s = 0.0;
            for (int i = j; i < m; ++i) s += v[i] * M(i, c);
            for (int i = j; i < m; ++i) M(i, c) -= 2.0 * s * v[i];
        }
        double s = 0.0;
        for (int i = j; i < m; ++i) s += v[i] * w[i];
        for (int i = j; i < m; ++i) w[i] -= 2.0 * s * v[i];
        for (int c = j + 1; c < k; ++c) cn[c] -= M(j, c) * M(j, c);
        // recompute the downdated norms exactly where cancellation looms
        for (int c = j + 1; c < k; ++c) {
            if (cn[c] < 1e-8 * std::fabs(cn[c]) + 1e-300 || cn[c] < 0) {
                double t = 0.0;
                for (int i = j + 1; i < m; ++i) t += M(i, c) * M(i, c);
                cn[c] = t;
            }
        }
        rank = j + 1;
    }
    // minimum-norm solution (complete orthogonal decomposition): Householder reflections from
    // the right zero R12 in [R11 R12] = [T 0] Q2, then u = P Q2^T [T^-1 (-(Q^T w)[:rank]); 0]
    std::vector<Vec>& right = wk.right;
    if (static_cast<int>(right.size()) < rank) right.resize(rank);
    if (rank < k) {
        for (int i = rank - 1; i >= 0; --i) {
            // reflector on the entries (i, i) and (i, rank..k-1) of row i
            Vec& rv = right[i];
            zeros(rv, k);
            double nrm = M(i, i) * M(i, i);
            for (int c = rank; c < k; ++c) nrm += M(i, c) * M(i, c);
            nrm = std::sqrt(nrm);
            const double alpha = M(i, i) > 0 ? -nrm : nrm;
            rv[i] = M(i, i) - alpha;
            for (int c = rank; c < k; ++c) rv[c] = M(i, c);
            double vn = rv[i] * rv[i];
            for (int c = rank; c < k; ++c) vn += rv[c] * rv[c];
            vn = std::sqrt(vn);
            if (vn > 0.0) {
                rv[i] /= vn;
                for (int c = rank; c < k; ++c) rv[c] /= vn;
                for (int row = 0; row <= i; ++row) {
                    double s = M(row, i) * rv[i];
                    for (int c = rank; c < k; ++c) s += M(row, c) * rv[c];
                    M(row, i) -= 2.0 * s * rv[i];
                    for (int c = rank; c < k; ++c) M(row, c) -= 2.0 * s * rv[c];
                }
            }
        }
    }
    Vec& z = wk.z;
    zeros(z, k);
    for (int i = rank - 1; i >= 0; --i) {
        double s = -w[i];
        for (int c = i + 1; c < rank; ++c) s -= M(i, c) * z[c];
        z[i] = s / M(i, i);
    }
    // [R11 R12] = [T 0] H_0 ... H_{rank-1}: u = H_{rank-1} ... H_0 z (H_0 applied first)
    if (rank < k) {
        for (int i = 0; i < rank; ++i) {
            const Vec& rv = right[i];
            double s = rv[i] * z[i];
            for (int c = rank; c < k; ++c) s += rv[c] * z[c];
            z[i] -= 2.0 * s * rv[i];
            for (int c = rank; c < k; ++c) z[c] -= 2.0 * s * rv[c];
        }
    }
    Vec& u = wk.u;
    zeros(u, k);
    for (int i = 0; i < k; ++i) u[perm[i]] = z[i];
}

}  // namespace

QpResult solve_qp(const Vec& h, const Vec& f, const Mat& A_in, const Vec& lo_in,
                  const Vec& hi_in, const Vec& v0, double tol) {
    const int nv = static_cast<int>(f.size());
    QpResult res;
    Work& wk = work();
    // unit-norm rows, zero rows dropped
    std::vector<int>& keep = wk.keep;
    keep.clear();
    for (int i = 0; i < A_in.rows; ++i)
        if (dot(A_in.row(i), A_in.row(i), nv) > 0.0) keep.push_back(i);
    const int m = static_cast<int>(keep.size());
    Mat& A = wk.A;
    shape(A, m, nv);
    Vec &lo = wk.lo, &hi = wk.hi, &scale = wk.scale;
    lo.resize(m);
    hi.resize(m);
    scale.resize(m);
    for (int k = 0; k < m; ++k) {
        const int i = keep[k];
        const double nr = std::sqrt(dot(A_in.row(i), A_in.row(i), nv));
        scale[k] = nr;
        for (int j = 0; j < nv; ++j) A(k, j) = A_in(i, j) / nr;
        lo[k] = lo_in[i] / nr;
        hi[k] = hi_in[i] / nr;
    }
    double fmax = 0.0;
    for (int j = 0; j < nv; ++j) {
        fmax = std::max(fmax, std::fabs(f[j]));
        if (!(h[j] >= 0.0) || (h[j] == 0.0 && f[j] != 0.0)) {
            res.reason = "unsupported Hessian (negative, or a flat coordinate with a linear term)";
            return res;
        }
    }
    Vec &sq = wk.sq, &w = wk.w;
    sq.resize(nv);
    w.resize(nv);
    double sqmax = 0.0;
    for (int j = 0; j < nv; ++j) {
        sq[j] = std::sqrt(h[j]);
        sqmax = std::max(sqmax, sq[j]);
    }
    Vec& v = wk.v;
    v = v0;
    // working set: row index, side (+1 upper, -1 lower, 0 both bounds equal)
    std::vector<int>& W = wk.W;
    W.clear();
    std::vector<int>& side = wk.side;
    side.assign(m, 2);  // 2: not in W
    for (int k = 0; k < m; ++k)
        if (lo[k] == hi[k]) {
            W.push_back(k);
            side[k] = 0;
        }
    const int max_iter = 20 * (m + nv) + 100;
    const Mat& R = wk.X;
    Vec& lamW = wk.lamW;
    auto factor = [&](int& rank) {
        qr_columns(A, W, nv, wk);
        rank = 0;
        for (int j = 0; j < std::min<int>(nv, static_cast<int>(W.size())); ++j)
            if (std::fabs(R(j, j)) > 1e-12) rank = j + 1; else break;
    };
    auto multipliers = [&](const Vec& g) {
        // A_W^T lam = -g: Q R lam = -g  =>  R lam = -(Q^T g)[:w]
        const int wn = static_cast<int>(W.size());
        Vec& e = wk.e;
        e = g;
        apply_qt(wk, e.data(), nv);
        lamW.assign(wn, 0.0);
        for (int i = wn - 1; i >= 0; --i) {
            double s = -e[i];
            for (int c = i + 1; c < wn; ++c) s -= R(i, c) * lamW[c];
            lamW[i] = s / R(i, i);
        }
    };
    bool optimal = false;
    int it = 0;
    Vec g(nv), p(nv);
    for (; it < max_iter; ++it) {
        int rank = 0;
        factor(rank);
        if (rank < static_cast<int>(W.size())) {
            // dependent working rows (degenerate equality rows): drop the dependent one
            const int drop = W[rank];
            side[drop] = 2;
            W.erase(W.begin() + rank);
            continue;
        }
        const int wn = static_cast<int>(W.size());
        const int nz = nv - wn;
        for (int j = 0; j < nv; ++j) g[j] = h[j] * v[j] + f[j];
        zeros(p, nv);
        if (nz > 0) {
            Mat& Z = wk.Z;
            shape(Z, nv, nz);
            Vec& e = wk.e;
            for (int c = 0; c < nz; ++c) {
                zeros(e, nv);
                e[wn + c] = 1.0;
                apply_q(wk, e.data(), nv);
                for (int i = 0; i < nv; ++i) Z(i, c) = e[i];
            }
            Mat& DZ = wk.DZ;
            shape(DZ, nv, nz);
            for (int i = 0; i < nv; ++i)
                for (int c = 0; c < nz; ++c) DZ(i, c) = sq[i] * Z(i, c);
            for (int j = 0; j < nv; ++j) w[j] = sq[j] > 0.0 ? g[j] / sq[j] : 0.0;
            // Z has orthonormal columns: a column of D Z below 1e-13 max sqrt(h) is round-off
            lsq_pivoted(DZ, w, 1e-13, 1e-13 * sqmax, wk);
            const Vec& u = wk.u;
            for (int i = 0; i < nv; ++i) p[i] = dot(Z.row(i), u.data(), nz);
        }
        double pn = 0.0, vn = 0.0;
        for (int j = 0; j < nv; ++j) {
            pn = std::max(pn, std::fabs(p[j]));
            vn = std::max(vn, std::fabs(v[j]));
        }
        // the decrease the step offers: g^T p + 1/2 p^T H p (<= 0)
        double dec = 0.0;
        for (int j = 0; j < nv; ++j) dec += g[j] * p[j] + 0.5 * h[j] * p[j] * p[j];
        if (pn <= 1e-13 * (1.0 + vn) || dec >= -1e-28 * (1.0 + fmax * fmax)) {
            multipliers(g);
            int worst = -1;
            double worst_val = 0.0;
            double lmax = 1.0;
            for (double l : lamW) lmax = std::max(lmax, std::fabs(l));
            for (int i = 0; i < wn; ++i) {
                const int s = side[W[i]];
                if (s == 0) continue;
                const double signed_l = s * lamW[i];  // must be >= 0
                if (signed_l < -1e-12 * lmax && signed_l < worst_val) {
                    worst_val = signed_l;
                    worst = i;
                }
            }
            if (worst < 0) {
                optimal = true;
                break;
            }
            side[W[worst]] = 2;
            W.erase(W.begin() + worst);
            continue;
        }
        // ratio test
        double alpha = 1.0;
        int block = -1, block_side = 0;
        for (int k = 0; k < m; ++k) {
            if (side[k] != 2) continue;
            const double ap = dot(A.row(k), p.data(), nv);
            if (std::fabs(ap) <= 1e-14 * pn) continue;
            const double av = dot(A.row(k), v.data(), nv);
            if (ap > 0.0 && std::isfinite(hi[k])) {
                const double t = std::max(0.0, (hi[k] - av) / ap);
                if (t < alpha) {
                    alpha = t;
                    block = k;
                    block_side = 1;
                }
            } else if (ap < 0.0 && std::isfinite(lo[k])) {
                const double t = std::max(0.0, (lo[k] - av) / ap);
                if (t < alpha) {
                    alpha = t;
                    block = k;
                    block_side = -1;
                }
            }
        }
        for (int j = 0; j < nv; ++j) v[j] += alpha * p[j];
        if (block >= 0) {
            W.push_back(block);
            side[block] = block_side;
        }
    }
    res.iterations = it;
    if (!optimal) {
        res.reason = "active set did not converge";
        return res;
    }
    // KKT certificate on the scaled problem: stationarity, feasibility, signs, complementarity
    Vec& lam = wk.lam;
    zeros(lam, m);
    for (std::size_t i = 0; i < W.size(); ++i) lam[W[i]] = lamW[i];
    double gmax = 1.0;
    Vec& r = wk.r;
    r.resize(nv);
    for (int j = 0; j < nv; ++j) {
        r[j] = h[j] * v[j] + f[j];
        gmax = std::max(gmax, std::fabs(r[j]));
    }
    for (int k = 0; k < m; ++k)
        if (lam[k] != 0.0)
            for (int j = 0; j < nv; ++j) r[j] += A(k, j) * lam[k];
    double lmax = 1.0;
    for (double l : lam) lmax = std::max(lmax, std::fabs(l));
    for (int j = 0; j < nv; ++j)
        if (!(std::fabs(r[j]) <= 1e-9 * std::max(gmax, lmax))) {
            res.reason = "KKT stationarity not met";
            return res;
        }
    for (int k = 0; k < m; ++k) {
        const double av = dot(A.row(k), v.data(), nv);
        const double slack = tol * (1.0 + std::min(std::fabs(lo[k]), std::fabs(hi[k])));
        if (!(av >= lo[k] - slack && av <= hi[k] + slack)) {
            res.reason = "constraint violated";
            return res;
        }
        if (lam[k] > 1e-12 * lmax && lo[k] != hi[k] && std::fabs(av - hi[k]) > slack) {
            res.reason = "complementarity not met";
            return res;
        }
        if (lam[k] < -1e-12 * lmax && lo[k] != hi[k] && std::fabs(av - lo[k]) > slack) {
            res.reason = "complementarity not met";
            return res;
        }
    }
    for (int j = 0; j < nv; ++j)
        if (!std::isfinite(v[j])) {
            res.reason = "non-finite answer";
            return res;
        }
    res.v = v;
    res.lam.assign(A_in.rows, 0.0);
    for (int k = 0; k < m; ++k) res.lam[keep[k]] = lam[k] / scale[k];
    res.ok = true;
    return res;
}

}  // namespace dexik
