// HQP cascade and CLIK augmented projection (see cascade.hpp and dexik/solvers/hqp.py).
#include "cascade.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "qp.hpp"

namespace dexik {
namespace {

const double kInf = std::numeric_limits<double>::infinity();

// a[j] = sum_t g[t] B(t, j) for j < r (B: n x >= r, row-major), each sum over t = 0..n-1 in
// order as the plain loop forms it (bitwise the same: a zero g[t] adds +-0 to a sum that starts
// at +0 and so is skipped), row by row of B so that the inner loop is contiguous
void row_times(const double* g, const Mat& B, int n, int r, double* a) {
    std::fill(a, a + r, 0.0);
    for (int t = 0; t < n; ++t) {
        const double gt = g[t];
        if (gt == 0.0) continue;
        const double* bt = B.row(t);
        for (int j = 0; j < r; ++j) a[j] += gt * bt[j];
    }
}

// sum of the squares of g (length n) in order, zeros skipped (bitwise the plain loop's)
double sq_norm(const double* g, int n) {
    double s = 0.0;
    for (int t = 0; t < n; ++t)
        if (g[t] != 0.0) s += g[t] * g[t];
    return s;
}

// Frozen inequality rows lo <= G x <= hi of the levels already solved; beta their bands.
struct Frozen {
    Vec G;  // the rows, stacked (row-major, n columns each)
    Vec lo, hi, beta;
    std::vector<int> unit;  // the one nonzero column of a row with a single nonzero, else -1
    int ncols = 0;
    int m() const { return static_cast<int>(lo.size()); }
    const double* row(int i) const { return G.data() + static_cast<std::size_t>(i) * ncols; }
    // g_i v (a row with one nonzero: that product, which the full dot product equals exactly)
    double gdot(int i, const double* v) const {
        const int j = unit[i];
        return j >= 0 ? row(i)[j] * v[j] : dot(row(i), v, ncols);
    }

    // ||g_i||^2 and g_i B (row_times, sq_norm: a row with one nonzero has that one term)
    double sq_norm(int i) const {
        const int j = unit[i];
        return j >= 0 ? row(i)[j] * row(i)[j] : dexik::sq_norm(row(i), ncols);
    }
    void times(int i, const Mat& B, int r, double* a) const {
        const int j = unit[i];
        if (j < 0) return row_times(row(i), B, ncols, r, a);
        const double g = row(i)[j];
        const double* bj = B.row(j);
        for (int c = 0; c < r; ++c) a[c] = 0.0 + g * bj[c];
    }

    void add_row(const double* c, double l, double u, const Vec& x, double band) {
        const int n = static_cast<int>(x.size());
        ncols = n;
        int nz = 0, last = -1;
        for (int j = 0; j < n; ++j)
            if (c[j] != 0.0) {
                ++nz;
                last = j;
            }
        G.insert(G.end(), c, c + n);
        unit.push_back(nz == 1 ? last : -1);
        const double cx = gdot(m(), x.data());
        const double w_lo = std::max(0.0, l - cx), w_hi = std::max(0.0, cx - u);
        const double b = band * (1.0 + std::fabs(cx));
        lo.push_back(l - w_lo - b);
        hi.push_back(u + w_hi + b);
        beta.push_back(b);
    }

    // bounds of G dx around x0, widened to contain [-beta, beta]
    void relative(const Vec& x0, Vec& lo_r, Vec& hi_r) const {
        lo_r.resize(m());
        hi_r.resize(m());
        for (int i = 0; i < m(); ++i) {
            const double gx = gdot(i, x0.data());
            lo_r[i] = std::min(lo[i] - gx, -beta[i]);
            hi_r[i] = std::max(hi[i] - gx, beta[i]);
        }
    }
};

// norms of the first k columns of M
Vec column_norms(const Mat& M, int k) {
    Vec out(k, 0.0);
    for (int i = 0; i < M.rows; ++i)
        for (int j = 0; j < k; ++j) out[j] += M(i, j) * M(i, j);
    for (double& e : out) e = std::sqrt(e);
    return out;
}

// Whether s = g . b_j (a frozen row g, ||g||^2 = ng2, on a coordinate column b_j of norm bn) is
// round-off of the product and not a coupling: |s| <= 64 eps ||g|| ||b_j||. A frozen row in the
// span of the level's own rows (the coordinates' y part) has flat coordinates t with exactly zero
// products; kept as ~1e-17, they let the QP satisfy the row by moving t by ~1e17 along a
// direction of zero curvature, which destroys every higher level to rounding of that size
// (tests/solvers/data/cascade_roundoff_coupling.npz).
bool below_roundoff(double s, double ng2, double bn) {
    return std::fabs(s) <= 64.0 * std::numeric_limits<double>::epsilon() * std::sqrt(ng2) * bn;
}

// whether x + step meets the level's own rows (C, l, u; may be null) and the frozen rows
bool feasible_step(const Vec& step, const LevelData* lev, const Frozen& fr, const Vec& x) {
    const int n = static_cast<int>(x.size());
    for (int i = 0; i < fr.m(); ++i) {
        // the bounds of Frozen::relative, row by row (no storage)
        const double gx = fr.gdot(i, x.data());
        const double lo = std::min(fr.lo[i] - gx, -fr.beta[i]);
        const double hi = std::max(fr.hi[i] - gx, fr.beta[i]);
        const double gs = fr.gdot(i, step.data());
        if (!(lo <= gs && gs <= hi)) return false;
    }
    if (lev != nullptr && lev->C.rows) {
        thread_local Vec xn;
        xn.resize(n);
        for (int j = 0; j < n; ++j) xn[j] = x[j] + step[j];
        for (int i = 0; i < lev->C.rows; ++i) {
            const double cx = dot(lev->C.row(i), xn.data(), n);
            if (!(lev->l[i] <= cx && cx <= lev->u[i])) return false;
        }
    }
    return true;
}

// The level's coordinates without an SVD, when M = A_k Z (m x r) has full rank min(m, r) with a
// margin: sigma_min(M) >= 1 / ||R^-1||_F (R the triangular factor) above both the rank threshold
// thr and 1e-5 ||A_k||_F >= 1e-5 ||M||_F (condition below ~1e5 sqrt(m): the answer then agrees
// with the SVD path's to rounding). m <= r: M^T = Q [R; 0] (Householder), M = L Q_1^T with
// L = R^T, W = [Q_1 L^-1, Q_2] and c = b - A x: M W = [I 0], so ||A x - b||^2 = ||y - c||^2 in
// x = x_{k-1} + Z W [y; t], the SVD path's problem with U_1^T and V_1 S_1^-1 replaced by I and
// Q_1 L^-1. m > r: M = Q [R; 0], W = R^-1, c = (Q^T (b - A x))[:r], rank r, no null space.
// W is formed only when a QP needs it; the unconstrained step W [c; 0] and the null-space basis
// Q_2 are applied from the reflectors.
struct HhLevel {
    bool wide = true;
    int m = 0, r = 0, k = 0, len = 0;
    Mat V;     // k unit reflectors of length len (v_j zero before entry j)
    Mat Rinv;  // R^-1, upper triangular k x k

    bool factor(const Mat& M, double thr, double fro_a) {
        m = M.rows;
        r = M.cols;
        wide = m <= r;
        k = wide ? m : r;
        len = wide ? r : m;
        // F: the k vectors factored, stored as rows (contiguous): the rows of M when wide, its
        // columns otherwise; after the factorization F(t, i) = R(i, t) for i <= t
        Mat F(k, len);
        for (int i = 0; i < m; ++i)
            for (int j = 0; j < r; ++j) {
                if (wide)
                    F(i, j) = M(i, j);
                else
                    F(j, i) = M(i, j);
            }
        V = Mat(k, len);
        for (int j = 0; j < k; ++j) {
            double* fj = F.row(j);
            double nrm = 0.0;
            for (int i = j; i < len; ++i) nrm += fj[i] * fj[i];
            nrm = std::sqrt(nrm);
            if (!(nrm > 0.0)) return false;
            double* v = V.row(j);
            const double alpha = fj[j] > 0 ? -nrm : nrm;
            for (int i = j; i < len; ++i) v[i] = fj[i];
            v[j] -= alpha;
            const double vn = std::sqrt(dot(v + j, v + j, len - j));
            for (int i = j; i < len; ++i) v[i] /= vn;
            for (int col = j; col < k; ++col) {
                double* fc = F.row(col);
                const double s = 2.0 * dot(v + j, fc + j, len - j);
                for (int i = j; i < len; ++i) fc[i] -= s * v[i];
            }
        }
        Rinv = Mat(k, k);
        double sq = 0.0;
        for (int col = 0; col < k; ++col)
            for (int i = col; i >= 0; --i) {
                double s = i == col ? 1.0 : 0.0;
                for (int t = i + 1; t <= col; ++t) s -= F(t, i) * Rinv(t, col);
                Rinv(i, col) = s / F(i, i);
                sq += Rinv(i, col) * Rinv(i, col);
            }
        if (!(std::isfinite(sq) && sq > 0.0)) return false;
        const double lower = 1.0 / std::sqrt(sq);
        return lower > thr && lower > 1e-5 * fro_a;
    }

    // the level's c from the residual b - A x
    Vec coords(const Vec& resid) const {
        if (wide) return resid;
        Vec e = resid;  // Q^T resid = H_{k-1} ... H_0 resid
        for (int j = 0; j < k; ++j) reflect(j, e.data());
        e.resize(r);
        return e;
    }

    // u = W [y; 0] (length r)
    Vec apply(const Vec& y) const {
        if (!wide) {
            Vec u(r, 0.0);
            for (int i = 0; i < k; ++i) u[i] = dot(Rinv.row(i) + i, y.data() + i, k - i);
            return u;
        }
        // wide: Q_1 L^-1 y with L^-1 = R^-T: z = R^-T y, then Q [z; 0] = H_0 ... H_{k-1} [z; 0]
        Vec z(r, 0.0);
        for (int i = 0; i < k; ++i) {
            double s = 0.0;
            for (int t = 0; t <= i; ++t) s += Rinv(t, i) * y[t];
            z[i] = s;
        }
        for (int j = k - 1; j >= 0; --j) reflect(j, z.data());
        return z;
    }

    // Q_2 (r x (r - m)), the null-space basis (empty when m >= r)
    Mat null_basis() const {
        const int q = wide ? r - m : 0;
        Mat N(r, q);
        Vec e(r);
        for (int c = 0; c < q; ++c) {
            std::fill(e.begin(), e.end(), 0.0);
            e[m + c] = 1.0;
            for (int j = k - 1; j >= 0; --j) reflect(j, e.data());
            for (int i = 0; i < r; ++i) N(i, c) = e[i];
        }
        return N;
    }

    // W (r x r)
    Mat full() const {
        if (!wide) return Rinv;
        Mat W(r, r);
        Vec y(k), col;
        for (int j = 0; j < k; ++j) {
            std::fill(y.begin(), y.end(), 0.0);
            y[j] = 1.0;
            col = apply(y);
            for (int i = 0; i < r; ++i) W(i, j) = col[i];
        }
        const Mat N = null_basis();
        for (int i = 0; i < r; ++i)
            for (int j = m; j < r; ++j) W(i, j) = N(i, j - m);
        return W;
    }

    void reflect(int j, double* e) const {
        const double* v = V.row(j);
        const double s = 2.0 * dot(v + j, e + j, len - j);
        if (s != 0.0)
            for (int i = j; i < len; ++i) e[i] -= s * v[i];
    }
};

}  // namespace

CascadeResult hqp_cascade(const std::vector<LevelData>& levels, int n, const CascadeOptions& opt) {
    CascadeResult res;
    const double lam2 = opt.damping * opt.damping;
    Vec x(n, 0.0);
    Mat Z = Mat::eye(n);  // n x r
    bool z_eye = true;    // Z is still the identity: products with it are copies (exact)
    Frozen fr;
    // what each solved level fixed, for the certificate of the whole answer: equality rows
    // (and pinned rows) with the value a x they had when their level was solved
    std::vector<const double*> held_row;
    std::vector<double> held_val;
    std::vector<int> held_level;
    for (std::size_t k = 0; k < levels.size(); ++k) {
        const LevelData& lev = levels[k];
        const int r = Z.cols;
        const int me = lev.A.rows, mi = lev.C.rows;
        if (r == 0) {
            res.ranks.push_back(0);
            for (int i = 0; i < mi; ++i) fr.add_row(lev.C.row(i), lev.l[i], lev.u[i], x, opt.band);
            continue;
        }
        int rho = 0;
        Mat ZV;
        Vec sig, c;
        HhLevel hh;
        bool lazy = false;  // the level's coordinates from hh (W formed only for a QP)
        if (me && opt.householder_levels && lam2 == 0.0) {
            const double fa = fro(lev.A);
            if (hh.factor(z_eye ? lev.A : matmul(lev.A, Z), std::max(opt.rank_tol * fa, 1e-300),
                          fa)) {
                Vec resid = lev.b;
                const Vec Ax = matvec(lev.A, x.data());
                for (int i = 0; i < me; ++i) resid[i] -= Ax[i];
                c = hh.coords(resid);
                rho = hh.k;
                sig.assign(rho, 1.0);
                lazy = true;
            }
        }
        if (lazy) {
            // ZV = Z W is formed below only when the level needs a QP
        } else if (me) {
            const Mat M = z_eye ? lev.A : matmul(lev.A, Z);
            const Svd sv = svd_full(M);
            const double thr = std::max(opt.rank_tol * fro(lev.A), 1e-300);
            for (double s : sv.S)
                if (s > thr) ++rho;
            ZV = z_eye ? sv.V : matmul(Z, sv.V);
            sig.assign(sv.S.begin(), sv.S.begin() + rho);
            Vec resid = lev.b;
            const Vec Ax = matvec(lev.A, x.data());
            for (int i = 0; i < me; ++i) resid[i] -= Ax[i];
            c.assign(rho, 0.0);
            for (int j = 0; j < rho; ++j) {
                double s = 0.0;
                for (int i = 0; i < me; ++i) s += sv.U(i, j) * resid[i];
                c[j] = s;
            }
        } else {
            ZV = Z;
        }
        res.ranks.push_back(rho);
        Vec hy(rho, 1.0);
        if (lam2 > 0.0)
            for (int j = 0; j < rho; ++j) hy[j] = 1.0 + lam2 / (sig[j] * sig[j]);
        if (rho == 0 && mi == 0) continue;
        Vec step(n, 0.0);
        if (lazy) {  // hy = sig = 1
            const Vec u = hh.apply(c);
            if (z_eye)
                step = u;
            else
                for (int i = 0; i < n; ++i) step[i] = dot(Z.row(i), u.data(), r);
        } else {
            for (int j = 0; j < rho; ++j) {
                const double coef = c[j] / (hy[j] * sig[j]);
                for (int i = 0; i < n; ++i) step[i] += ZV(i, j) * coef;
            }
        }
        if (mi == 0 && fr.m() == 0) {
            for (int i = 0; i < n; ++i) x[i] += step[i];
        } else if (opt.unconstrained_first && feasible_step(step, &lev, fr, x)) {
            for (int i = 0; i < n; ++i) x[i] += step[i];
            ++res.shortcuts;
        } else {
            if (lazy) ZV = z_eye ? hh.full() : matmul(Z, hh.full());
            Mat B = ZV;
            for (int i = 0; i < n; ++i)
                for (int j = 0; j < rho; ++j) B(i, j) /= sig[j];
            const int nv = r + mi;
            Vec h(nv, 1.0), f(nv, 0.0);
            for (int j = 0; j < rho; ++j) {
                h[j] = hy[j];
                f[j] = -c[j];
            }
            for (int j = rho; j < r; ++j) h[j] = 0.0;
            // the QP's rows, filled in place (at most the frozen rows and the level's)
            Mat Aq(fr.m() + mi, nv);
            int nq = 0;
            Vec lo, hi;
            lo.reserve(Aq.rows);
            hi.reserve(Aq.rows);
            if (fr.m()) {
                Vec lo_f, hi_f;
                fr.relative(x, lo_f, hi_f);
                const Vec bn = column_norms(B, r);
                for (int i = 0; i < fr.m(); ++i) {
                    double* a = Aq.row(nq);
                    double na = 0.0;
                    const double ng = fr.sq_norm(i);
                    fr.times(i, B, r, a);
                    for (int j = 0; j < r; ++j) {
                        if (below_roundoff(a[j], ng, bn[j])) a[j] = 0.0;
                        na += a[j] * a[j];
                    }
                    if (std::sqrt(na) > 1e-12 * (1.0 + std::sqrt(ng))) {
                        ++nq;
                        lo.push_back(lo_f[i]);
                        hi.push_back(hi_f[i]);
                    }
                }
            }
            Vec v0(nv, 0.0);
            const Vec Cx = matvec(lev.C, x.data());
            for (int i = 0; i < mi; ++i) {
                double* a = Aq.row(nq);
                std::fill(a, a + nv, 0.0);
                row_times(lev.C.row(i), B, n, r, a);
                a[r + i] = -1.0;
                const double l_rel = lev.l[i] - Cx[i], u_rel = lev.u[i] - Cx[i];
                ++nq;
                lo.push_back(l_rel);
                hi.push_back(u_rel);
                v0[r + i] = -std::min(std::max(0.0, l_rel), u_rel);
            }
            Aq.rows = nq;
            Aq.a.resize(static_cast<std::size_t>(nq) * nv);
            const QpResult qr = solve_qp(h, f, Aq, lo, hi, v0, opt.tolerance);
            ++res.qp_count;
            res.qp_iterations += qr.iterations;
            if (!qr.ok) {
                res.reason = "level " + std::to_string(k) + ": " + qr.reason;
                return res;
            }
            for (int i = 0; i < n; ++i) x[i] += dot(B.row(i), qr.v.data(), r);
        }
        if (lazy && ZV.rows == 0)
            Z = z_eye ? hh.null_basis() : matmul(Z, hh.null_basis());
        else
            Z = cols_of(ZV, rho, r);
        if (me) z_eye = false;
        for (int i = 0; i < me; ++i) {
            held_row.push_back(lev.A.row(i));
            held_val.push_back(dot(lev.A.row(i), x.data(), n));
            held_level.push_back(static_cast<int>(k));
        }
        for (int i = 0; i < mi; ++i)
            if (lev.l[i] == lev.u[i] && std::isfinite(lev.l[i])) {
                held_row.push_back(lev.C.row(i));
                held_val.push_back(dot(lev.C.row(i), x.data(), n));
                held_level.push_back(static_cast<int>(k));
            }
        if (mi) {
            // freeze: rows with l == u (finite) are equalities in all but name and leave Z;
            // the others join the frozen rows with their achieved violation and a band
            std::vector<int> pinned;
            for (int i = 0; i < mi; ++i) {
                if (lev.l[i] == lev.u[i] && std::isfinite(lev.l[i]))
                    pinned.push_back(i);
                else
                    fr.add_row(lev.C.row(i), lev.l[i], lev.u[i], x, opt.band);
            }
            if (!pinned.empty() && Z.cols) {
                Mat Cp(static_cast<int>(pinned.size()), n);
                for (std::size_t i = 0; i < pinned.size(); ++i)
                    std::copy(lev.C.row(pinned[i]), lev.C.row(pinned[i]) + n,
                              Cp.row(static_cast<int>(i)));
                const Svd sv = svd_full(matmul(Cp, Z));
                const double thr = std::max(opt.rank_tol * fro(Cp), 1e-300);
                int rank = 0;
                for (double s : sv.S)
                    if (s > thr) ++rank;
                Z = cols_of(matmul(Z, sv.V), rank, Z.cols);
                z_eye = false;
            }
        }
    }
    if (opt.min_norm && Z.cols) {
        const int r = Z.cols;
        Vec ztx(r, 0.0);
        for (int j = 0; j < r; ++j)
            for (int i = 0; i < n; ++i) ztx[j] += Z(i, j) * x[i];
        Vec step(n, 0.0);
        for (int i = 0; i < n; ++i) step[i] = -dot(Z.row(i), ztx.data(), r);
        if (fr.m() == 0) {
            for (int i = 0; i < n; ++i) x[i] += step[i];
        } else if (opt.unconstrained_first && feasible_step(step, nullptr, fr, x)) {
            for (int i = 0; i < n; ++i) x[i] += step[i];
            ++res.shortcuts;
        } else {
            Vec lo_f, hi_f;
            fr.relative(x, lo_f, hi_f);
            Mat Aq(fr.m(), r);
            int nq = 0;
            Vec lo, hi;
            const Vec zn = column_norms(Z, r);
            for (int i = 0; i < fr.m(); ++i) {
                double* a = Aq.row(nq);
                double na = 0.0;
                const double ng = fr.sq_norm(i);
                fr.times(i, Z, r, a);
                for (int j = 0; j < r; ++j) {
                    if (below_roundoff(a[j], ng, zn[j])) a[j] = 0.0;
                    na += a[j] * a[j];
                }
                if (std::sqrt(na) > 1e-12 * (1.0 + std::sqrt(ng))) {
                    ++nq;
                    lo.push_back(lo_f[i]);
                    hi.push_back(hi_f[i]);
                }
            }
            Aq.rows = nq;
            Aq.a.resize(static_cast<std::size_t>(nq) * r);
            const QpResult qr = solve_qp(Vec(r, 1.0), ztx, Aq, lo, hi, Vec(r, 0.0), opt.tolerance);
            ++res.qp_count;
            res.qp_iterations += qr.iterations;
            if (!qr.ok) {
                res.reason = "regularization level: " + qr.reason;
                return res;
            }
            for (int i = 0; i < n; ++i) x[i] += dot(Z.row(i), qr.v.data(), r);
        }
    }
    for (double e : x)
        if (!std::isfinite(e)) {
            res.reason = "non-finite velocity";
            return res;
        }
    // Certificate of the whole answer (each level QP has its own KKT certificate; this one
    // catches a later level that moved what an earlier one fixed): every held row keeps its
    // value and every frozen row stays within its band, to the tolerance relative to the size
    // of the products (||a||_1 ||x||_inf bounds their round-off).
    double xmax = 0.0;
    for (double e : x) xmax = std::max(xmax, std::fabs(e));
    auto l1 = [n](const double* a) {
        double s = 0.0;
        for (int j = 0; j < n; ++j) s += std::fabs(a[j]);
        return s;
    };
    for (std::size_t i = 0; i < held_row.size(); ++i) {
        const double ax = dot(held_row[i], x.data(), n);
        const double slack =
            opt.tolerance * (1.0 + std::fabs(held_val[i]) + l1(held_row[i]) * xmax);
        if (!(std::fabs(ax - held_val[i]) <= slack)) {
            res.reason = "certificate: a row of level " + std::to_string(held_level[i]) +
                         " moved by a lower level";
            return res;
        }
    }
    for (int i = 0; i < fr.m(); ++i) {
        const double gx = fr.gdot(i, x.data());
        const double slack = opt.tolerance * (1.0 + l1(fr.row(i)) * xmax);
        if (!(gx >= fr.lo[i] - slack && gx <= fr.hi[i] + slack)) {
            res.reason = "certificate: a frozen inequality row left its band";
            return res;
        }
    }
    res.x = std::move(x);
    res.ok = true;
    (void)kInf;
    return res;
}

ClikResult clik_augmented(const std::vector<ClikLevel>& levels, int n, double rcond) {
    ClikResult out;
    out.y.assign(n, 0.0);
    Mat N;  // empty: identity
    bool have_n = false;
    const std::size_t last = levels.empty() ? 0 : levels.size() - 1;
    for (std::size_t k = 0; k < levels.size(); ++k) {
        const ClikLevel& lv = levels[k];
        const int m = lv.A.rows;
        // term = A^+ target (rank cutoff rcond * s_max)
        const Svd sv = svd_full(lv.A);
        int rank = 0;
        if (!sv.S.empty() && sv.S[0] > 0.0)
            for (double s : sv.S)
                if (s > rcond * sv.S[0]) ++rank;
        Vec term(n, 0.0);
        for (int j = 0; j < rank; ++j) {
            double s = 0.0;
            for (int i = 0; i < m; ++i) s += sv.U(i, j) * lv.target[i];
            s /= sv.S[j];
            for (int i = 0; i < n; ++i) term[i] += sv.V(i, j) * s;
        }
        out.ranks.push_back(rank);
        if (have_n) {
            for (int i = 0; i < n; ++i) out.y[i] += dot(N.row(i), term.data(), n);
        } else {
            for (int i = 0; i < n; ++i) out.y[i] += term[i];
        }
        if (k == last) break;
        if (!have_n) {
            // N_1 = I - V_r V_r^T
            N = Mat::eye(n);
            for (int i = 0; i < n; ++i)
                for (int j = 0; j < n; ++j) {
                    double s = 0.0;
                    for (int t = 0; t < rank; ++t) s += sv.V(i, t) * sv.V(j, t);
                    N(i, j) -= s;
                }
            have_n = true;
        } else {
            const Mat AN = matmul(lv.A, N);
            const Svd sp = svd_full(AN);
            const double cut = rcond * fro(lv.A);
            int rp = 0;
            if (fro(lv.A) > 0.0)
                for (double s : sp.S)
                    if (s > cut) ++rp;
            for (int i = 0; i < n; ++i)
                for (int j = 0; j < n; ++j) {
                    double s = 0.0;
                    for (int t = 0; t < rp; ++t) s += sp.V(i, t) * sp.V(j, t);
                    N(i, j) -= lv.alpha * s;
                }
        }
    }
    return out;
}

}  // namespace dexik
