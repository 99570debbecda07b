// Python bindings of the compiled core: dexik._core (nanobind).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "cascade.hpp"
#include "csv_format.hpp"
#include "planar.hpp"
#include "bound_advance.hpp"
#include "step_plan.hpp"

namespace nb = nanobind;
using namespace nb::literals;

// spatial_bindings.cpp: dexik._core.SpatialTree and dexik._core.FreeHandStep
void bind_spatial(nb::module_& m);
// grasp_bindings.cpp: dexik._core.SpatialGrasp and dexik._core.SpatialGraspStep
void bind_spatial_grasp(nb::module_& m);

using CMat = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using CVec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using IVec = nb::ndarray<const std::int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using OutVec = nb::ndarray<nb::numpy, double, nb::ndim<1>>;

// the offsets of a step's output buffer, as dexik.solvers.fused reads them (also for
// grasp_bindings.cpp)
nb::dict step_layout_dict(const dexik::StepLayout& L) {
    nb::dict d;
    d["velocity"] = L.velocity;
    d["header"] = L.header;
    d["levels"] = L.levels;
    d["tasks"] = L.tasks;
    d["rows"] = L.rows;
    d["size"] = L.size;
    d["level_active"] = L.level_active;
    d["level_relaxed"] = L.level_relaxed;
    d["task_rows"] = L.task_rows;
    return d;
}

namespace {

OutVec to_numpy(const dexik::Vec& v) {
    auto* data = new double[v.size()];
    std::copy(v.begin(), v.end(), data);
    nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    return OutVec(data, {v.size()}, owner);
}

dexik::Mat rows_of(const CMat& M, std::int64_t r0, std::int64_t r1) {
    const int n = static_cast<int>(M.shape(1));
    dexik::Mat out(static_cast<int>(r1 - r0), n);
    const double* src = M.data() + r0 * n;
    std::copy(src, src + (r1 - r0) * n, out.a.begin());
    return out;
}

dexik::Vec seg(const CVec& v, std::int64_t r0, std::int64_t r1) {
    return dexik::Vec(v.data() + r0, v.data() + r1);
}

void check_counts(const IVec& counts, std::size_t total, const char* what) {
    std::int64_t s = 0;
    for (std::size_t i = 0; i < counts.shape(0); ++i) {
        if (counts(i) < 0) throw std::invalid_argument(std::string(what) + ": negative row count");
        s += counts(i);
    }
    if (static_cast<std::size_t>(s) != total)
        throw std::invalid_argument(std::string(what) + ": row counts sum to " + std::to_string(s) +
                                    ", the stacked rows hold " + std::to_string(total));
}

nb::tuple py_hqp_cascade(const CMat& A, const CVec& b, const CMat& C, const CVec& l, const CVec& u,
                         const IVec& me, const IVec& mi, double damping, double rank_tol,
                         double band, double tolerance, bool min_norm, bool unconstrained_first) {
    const int n = static_cast<int>(A.shape(1));
    if (C.shape(1) != A.shape(1)) throw std::invalid_argument("A and C have different columns");
    if (b.shape(0) != A.shape(0) || l.shape(0) != C.shape(0) || u.shape(0) != C.shape(0))
        throw std::invalid_argument("target or bounds do not match the rows");
    if (me.shape(0) != mi.shape(0)) throw std::invalid_argument("me and mi differ in length");
    check_counts(me, A.shape(0), "equality rows");
    check_counts(mi, C.shape(0), "inequality rows");
    std::vector<dexik::LevelData> levels(me.shape(0));
    std::int64_t ra = 0, rc = 0;
    for (std::size_t k = 0; k < levels.size(); ++k) {
        levels[k].A = rows_of(A, ra, ra + me(k));
        levels[k].b = seg(b, ra, ra + me(k));
        levels[k].C = rows_of(C, rc, rc + mi(k));
        levels[k].l = seg(l, rc, rc + mi(k));
        levels[k].u = seg(u, rc, rc + mi(k));
        ra += me(k);
        rc += mi(k);
    }
    dexik::CascadeOptions opt;
    opt.damping = damping;
    opt.rank_tol = rank_tol;
    opt.band = band;
    opt.tolerance = tolerance;
    opt.min_norm = min_norm;
    opt.unconstrained_first = unconstrained_first;
    dexik::CascadeResult res;
    {
        nb::gil_scoped_release release;
        res = dexik::hqp_cascade(levels, n, opt);
    }
    nb::object x = res.ok ? nb::cast(to_numpy(res.x)) : nb::none();
    return nb::make_tuple(res.ok, x, res.ranks, res.qp_count, res.shortcuts, res.qp_iterations,
                          res.reason);
}

nb::tuple py_clik_augmented(const CMat& A, const CVec& target, const IVec& m, const CVec& alpha,
                            double rcond) {
    const int n = static_cast<int>(A.shape(1));
    if (target.shape(0) != A.shape(0)) throw std::invalid_argument("target does not match rows");
    if (alpha.shape(0) != m.shape(0)) throw std::invalid_argument("alpha and m differ in length");
    check_counts(m, A.shape(0), "rows");
    std::vector<dexik::ClikLevel> levels(m.shape(0));
    std::int64_t r = 0;
    for (std::size_t k = 0; k < levels.size(); ++k) {
        levels[k].A = rows_of(A, r, r + m(k));
        levels[k].target = seg(target, r, r + m(k));
        levels[k].alpha = alpha(k);
        r += m(k);
    }
    dexik::ClikResult res;
    {
        nb::gil_scoped_release release;
        res = dexik::clik_augmented(levels, n, rcond);
    }
    return nb::make_tuple(to_numpy(res.y), res.ranks);
}

std::vector<double> dvec(const CVec& v) { return std::vector<double>(v.data(), v.data() + v.shape(0)); }

std::vector<std::int64_t> ivec(const IVec& v) {
    return std::vector<std::int64_t>(v.data(), v.data() + v.shape(0));
}

// complex values passed as interleaved (re, im) doubles
std::vector<dexik::cplx> cvec(const CVec& v) {
    if (v.shape(0) % 2) throw std::invalid_argument("complex array: odd number of doubles");
    std::vector<dexik::cplx> out(v.shape(0) / 2);
    for (std::size_t k = 0; k < out.size(); ++k) out[k] = dexik::cplx(v(2 * k), v(2 * k + 1));
    return out;
}

void check_index(const std::vector<std::int64_t>& idx, std::int64_t bound, const char* what) {
    for (auto i : idx)
        if (i < 0 || i >= bound)
            throw std::invalid_argument(std::string(what) + ": index " + std::to_string(i) +
                                        " outside [0, " + std::to_string(bound) + ")");
}

struct PyPlanarGrasp {
    dexik::PlanarGraspConsts c;
    std::size_t out_size = 0;

    PyPlanarGrasp(nb::dict d) {
        auto I = [&](const char* k) { return nb::cast<int>(d[k]); };
        auto D = [&](const char* k) { return dvec(nb::cast<CVec>(d[k])); };
        auto Ix = [&](const char* k) { return ivec(nb::cast<IVec>(d[k])); };
        auto C = [&](const char* k) { return cvec(nb::cast<CVec>(d[k])); };
        c.K = I("K"); c.L = I("L"); c.N = I("N"); c.n = I("n"); c.nv = I("nv");
        c.n_pairs = I("n_pairs");
        c.M = D("M"); c.y0 = D("y0");
        c.b_ptr = Ix("b_ptr"); c.b_col = Ix("b_col"); c.b_val = C("b_val");
        c.t = C("t"); c.prism_node = Ix("prism_node"); c.prism_w = C("prism_w");
        c.pair_flat = Ix("pair_flat"); c.prism_pair = Ix("prism_pair");
        c.prism_pair_joint = Ix("prism_pair_joint"); c.prism_pair_u = C("prism_pair_u");
        c.J_template = D("J_template"); c.C0 = C("C0"); c.C1 = C("C1"); c.C2 = D("C2");
        c.pt = Ix("pt"); c.xi_flat = Ix("xi_flat"); c.theta_col = Ix("theta_col");
        const auto base = C("base");
        if (base.size() != 1) throw std::invalid_argument("base: one complex number expected");
        c.base = base[0];
        const std::int64_t K = c.K, N = c.N, nv = c.nv, L = c.L, np_ = c.n_pairs;
        auto need = [](std::size_t got, std::int64_t want, const char* what) {
            if (static_cast<std::int64_t>(got) != want)
                throw std::invalid_argument(std::string(what) + ": " + std::to_string(got) +
                                            " values, expected " + std::to_string(want));
        };
        need(c.M.size(), (L + N) * nv, "M");
        need(c.y0.size(), L + N, "y0");
        need(c.b_ptr.size(), np_ + N + 1, "b_ptr");
        need(c.b_col.size(), c.b_ptr.back(), "b_col");
        need(c.b_val.size(), c.b_ptr.back(), "b_val");
        need(c.t.size(), K, "t");
        need(c.prism_w.size(), static_cast<std::int64_t>(c.prism_node.size()), "prism_w");
        need(c.pair_flat.size(), 2 * np_, "pair_flat");
        need(c.prism_pair_joint.size(), static_cast<std::int64_t>(c.prism_pair.size()), "prism_pair_joint");
        need(c.prism_pair_u.size(), static_cast<std::int64_t>(c.prism_pair.size()), "prism_pair_u");
        need(c.J_template.size(), 3 * N * nv, "J_template");
        need(c.C0.size(), N, "C0"); need(c.C1.size(), N, "C1"); need(c.C2.size(), N, "C2");
        need(c.xi_flat.size(), 2 * static_cast<std::int64_t>(c.pt.size()), "xi_flat");
        need(c.theta_col.size(), N, "theta_col");
        if (L != 2 * K + 2 * N) throw std::invalid_argument("L must be 2 K + 2 N");
        if (c.n > nv) throw std::invalid_argument("n exceeds nv");
        check_index(c.b_col, K, "b_col");
        check_index(c.prism_node, c.n, "prism_node");
        check_index(c.pair_flat, 3 * N * nv, "pair_flat");
        check_index(c.prism_pair, np_, "prism_pair");
        check_index(c.prism_pair_joint, K, "prism_pair_joint");
        check_index(c.pt, N, "pt");
        check_index(c.xi_flat, 3 * N * nv, "xi_flat");
        check_index(c.theta_col, nv, "theta_col");
        out_size = dexik::planar_output_size(c);
    }

    void evaluate(const CVec& x, nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> out) {
        if (static_cast<int>(x.shape(0)) != c.nv)
            throw std::invalid_argument("x has " + std::to_string(x.shape(0)) +
                                        " entries, the grasp has " + std::to_string(c.nv) + " variables");
        if (out.shape(0) != out_size)
            throw std::invalid_argument("out has " + std::to_string(out.shape(0)) +
                                        " entries, expected " + std::to_string(out_size));
        dexik::planar_grasp_evaluate(c, x.data(), out.data());
    }
};


// One fused control step (dexik.solvers.fused): a planar grasp, task descriptors, options.
using I8Vec = nb::ndarray<std::int8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using OutBuf = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

dexik::TaskDesc task_desc(nb::dict d, int nv) {
    dexik::TaskDesc t;
    auto has = [&](const char* k) { return d.contains(k); };
    auto F = [&](const char* k, double dflt) { return has(k) ? nb::cast<double>(d[k]) : dflt; };
    auto I = [&](const char* k, int dflt) { return has(k) ? nb::cast<int>(d[k]) : dflt; };
    auto B = [&](const char* k) { return has(k) && nb::cast<bool>(d[k]); };
    auto D = [&](const char* k) { return has(k) ? dvec(nb::cast<CVec>(d[k])) : dexik::Vec(); };
    auto X = [&](const char* k) {
        return has(k) ? ivec(nb::cast<IVec>(d[k])) : std::vector<std::int64_t>();
    };
    const int type = I("type", -1);
    if (type < 0 || type > 7) throw std::invalid_argument("task descriptor: unknown type");
    t.type = static_cast<dexik::TaskType>(type);
    t.level = I("level", 0);
    t.m = I("m", 0);
    t.equality = B("equality");
    t.weight = F("weight", 1.0);
    t.J = D("J");
    t.bound = B("bound");
    t.lower = F("lower", 0.0);
    t.upper = F("upper", 0.0);
    t.gamma = F("gamma", 0.5);
    t.gain.law = I("law", 0);
    t.gain.scale = F("scale", 1.0);
    t.gain.start = F("start", 0.0);
    t.gain.width = F("width", 1.0);
    t.gain.below = B("below");
    t.gain_input = I("gain_input", 0);
    t.threshold = B("threshold");
    t.th_on = F("th_on", 0.0);
    t.th_off = F("th_off", 0.0);
    t.th_below = B("th_below");
    t.reference = D("reference");
    t.idx = X("idx");
    t.about = X("about");
    t.about_const = F("about_const", 0.0);
    t.n_about = I("n_about", 1);
    t.absolute = B("absolute");
    t.lo_c = D("lo");
    t.hi_c = D("hi");
    t.cols = X("cols");
    t.K = D("K");
    check_index(t.idx, nv, "task idx");
    check_index(t.about, nv, "task about");
    check_index(t.cols, nv, "task cols");
    const bool fn = t.type == dexik::TaskType::Select || t.type == dexik::TaskType::Distance ||
                    t.type == dexik::TaskType::Centering;
    if (t.gain.law < 0 || t.gain.law > 3) throw std::invalid_argument("task: unknown gain law");
    if (fn && !t.bound && t.reference.size() != 1 && t.reference.size() != static_cast<std::size_t>(t.m))
        throw std::invalid_argument("task reference: 1 or m values expected");
    if ((t.type == dexik::TaskType::Select || t.type == dexik::TaskType::Centering) &&
        t.idx.size() != static_cast<std::size_t>(t.m))
        throw std::invalid_argument("task idx: m indices expected");
    if (t.type == dexik::TaskType::Distance && (t.idx.size() != 2 || t.m != 1))
        throw std::invalid_argument("distance task: two indices and one row expected");
    if (t.type == dexik::TaskType::RateBounds &&
        (t.lo_c.size() != static_cast<std::size_t>(t.m) || t.hi_c.size() != static_cast<std::size_t>(t.m)))
        throw std::invalid_argument("rate bounds: m bounds expected");
    if (t.type == dexik::TaskType::ContactPatch &&
        (t.lo_c.size() != t.cols.size() || t.hi_c.size() != t.cols.size() ||
         t.cols.size() > static_cast<std::size_t>(t.m)))
        throw std::invalid_argument("contact patch: one (col, lo, hi) per row expected");
    if (t.type == dexik::TaskType::ObjectPose && t.K.size() != 1 && t.K.size() != 3)
        throw std::invalid_argument("object pose: K has 1 or 3 values");
    if (t.n_about <= 0) throw std::invalid_argument("centering: n_about must be > 0");
    return t;
}

// the options of a step plan, from dexik.solvers.fused's resolver options (householder_levels:
// CascadeOptions' default where the dictionary does not give it)
dexik::StepOptions step_options(nb::dict o) {
    dexik::StepOptions opt;
    opt.hqp = nb::cast<bool>(o["hqp"]);
    opt.cascade.damping = 0.0;
    opt.cascade.rank_tol = nb::cast<double>(o["rank_tol"]);
    opt.cascade.band = nb::cast<double>(o["band"]);
    opt.cascade.tolerance = nb::cast<double>(o["tolerance"]);
    opt.cascade.min_norm = nb::cast<bool>(o["min_norm"]);
    opt.cascade.unconstrained_first = nb::cast<bool>(o["unconstrained_first"]);
    opt.rcond = nb::cast<double>(o["rcond"]);
    opt.clik_tol = nb::cast<double>(o["clik_tol"]);
    opt.continuous = nb::cast<bool>(o["continuous"]);
    if (o.contains("householder_levels"))
        opt.cascade.householder_levels = nb::cast<bool>(o["householder_levels"]);
    return opt;
}

struct PyStepPlan {
    std::unique_ptr<dexik::StepPlan> plan;

    PyStepPlan(const PyPlanarGrasp& grasp, nb::list tasks, int n_levels, nb::dict o) {
        const dexik::StepOptions opt = step_options(o);
        std::vector<dexik::TaskDesc> descs;
        for (nb::handle h : tasks) descs.push_back(task_desc(nb::cast<nb::dict>(h), grasp.c.nv));
        plan = std::make_unique<dexik::StepPlan>(grasp.c, std::move(descs), n_levels, opt);
    }

    nb::dict layout() const { return step_layout_dict(plan->layout()); }

    bool step(const CVec& x, const CVec& pose_d, const CVec& v_d, double dt, bool commit,
              I8Vec states, OutBuf out) {
        if (static_cast<int>(x.shape(0)) != plan->n_variables())
            throw std::invalid_argument("x: wrong number of variables");
        if (pose_d.shape(0) < 3 || v_d.shape(0) < 3)
            throw std::invalid_argument("pose_d and v_d: three values each");
        if (static_cast<int>(states.shape(0)) != plan->n_tasks())
            throw std::invalid_argument("states: one per task");
        if (out.shape(0) != plan->layout().size)
            throw std::invalid_argument("out: wrong size");
        return plan->step(x.data(), pose_d.data(), v_d.data(), dt, commit, states.data(),
                          out.data());
    }

    // dexik.simulate's per-run loop (bound_advance.hpp), the trajectory sample as six numbers
    void bind(I8Vec states, OutBuf out) { loop.bind(*plan, states, out); }

    int advance(const CVec& x, double px, double py, double phi, double vx, double vy,
                double omega, double dt, bool commit, OutBuf x_next) {
        const double pose_d[3] = {px, py, phi};
        const double v_d[3] = {vx, vy, omega};
        return loop.advance(*plan, x, pose_d, v_d, dt, commit, x_next);
    }

    dexik_py::BoundAdvance<dexik::StepPlan> loop;
};

}  // namespace

// for grasp_bindings.cpp: a task descriptor of dexik.solvers.fused
dexik::TaskDesc parse_task_desc(nb::dict d, int nv) { return task_desc(d, nv); }
dexik::StepOptions parse_step_options(nb::dict o) { return step_options(o); }

NB_MODULE(_core, m) {
    m.doc() = "dexik's compiled core: the HQP cascade with its own certified active-set QP, and "
              "the CLIK augmented projection (eq. 13)";
    nb::class_<PyStepPlan>(m, "StepPlan",
                           "One fused control step: planar model, built-in task rows, HQP "
                           "cascade or CLIK, reports (dexik.solvers.fused)")
        .def(nb::init<const PyPlanarGrasp&, nb::list, int, nb::dict>(), "grasp"_a, "tasks"_a,
             "n_levels"_a, "options"_a)
        .def("layout", &PyStepPlan::layout, "Offsets of the output buffer's fields")
        .def("step", &PyStepPlan::step, "x"_a, "pose_d"_a, "v_d"_a, "dt"_a, "commit"_a,
             "states"_a, "out"_a,
             "One step into out; False when the Python path must take it (see reason)")
        .def("bind", &PyStepPlan::bind, "states"_a, "out"_a,
             "The threshold states and the output buffer of advance() (kept referenced)")
        .def("advance", &PyStepPlan::advance, "x"_a, "px"_a, "py"_a, "phi"_a, "vx"_a, "vy"_a,
             "omega"_a, "dt"_a, "commit"_a, "x_next"_a,
             "step() on the bound buffers, the desired pose (px, py, phi) and twist (vx, vy, "
             "omega), and the Euler update x_next = x + dt velocity: 0 when the Python path "
             "must take the step (see reason), 1 done, 2 done with a non-finite x_next")
        .def_prop_ro("reason", [](const PyStepPlan& p) { return p.plan->reason(); });
    m.def("hqp_cascade", &py_hqp_cascade, "A"_a, "b"_a, "C"_a, "l"_a, "u"_a, "me"_a, "mi"_a,
          "damping"_a, "rank_tol"_a, "band"_a, "tolerance"_a, "min_norm"_a,
          "unconstrained_first"_a,
          "Lexicographic cascade over stacked level rows; returns (ok, x, ranks, qp_count, "
          "shortcuts, qp_iterations, reason)");
    m.def("clik_augmented", &py_clik_augmented, "A"_a, "target"_a, "m"_a, "alpha"_a, "rcond"_a,
          "pinv/augmented CLIK over stacked level rows; returns (y, ranks)");
    nb::class_<PyPlanarGrasp>(m, "PlanarGrasp",
                              "Planar grasp evaluation on constants flattened by Python "
                              "(dexik.kinematics.planar_compiled)")
        .def(nb::init<nb::dict>(), "consts"_a)
        .def_ro("out_size", &PyPlanarGrasp::out_size)
        .def("evaluate", &PyPlanarGrasp::evaluate, "x"_a, "out"_a,
             "Fill out (out_size doubles) with the evaluation at x");
    bind_spatial(m);
    bind_spatial_grasp(m);
    m.def(
        "format_csv_block",
        [](nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu> block,
           const std::vector<std::string>& statuses) {
            return dexik::format_csv_block(block.data(), block.shape(0), block.shape(1),
                                           statuses);
        },
        "block"_a, "statuses"_a,
        "CSV text of the rows of block (each value as repr(float), non-finite as nan), each "
        "followed by its status field (none when statuses is empty); rows end with \\r\\n");
    m.attr("ABI_VERSION") = 1;
}
