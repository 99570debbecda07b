// Python bindings of the spatial tree (spatial.hpp) and the free-hand step (freehand_step.hpp):
// dexik._core.SpatialTree and dexik._core.FreeHandStep, built on constants flattened by
// dexik.kinematics.spatial_compiled and dexik.solvers.freehand_compiled.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "freehand_step.hpp"
#include "spatial.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using CVec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using IVec = nb::ndarray<const std::int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using DOut = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using IOut = nb::ndarray<std::int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

std::vector<double> dvec(nb::handle h) {
    const CVec v = nb::cast<CVec>(h);
    return std::vector<double>(v.data(), v.data() + v.shape(0));
}

std::vector<std::int64_t> ivec(nb::handle h) {
    const IVec v = nb::cast<IVec>(h);
    return std::vector<std::int64_t>(v.data(), v.data() + v.shape(0));
}

void need(std::size_t got, std::size_t want, const std::string& what) {
    if (got != want)
        throw std::invalid_argument(what + ": " + std::to_string(got) + " values, expected " +
                                    std::to_string(want));
}

void check_index(const std::vector<std::int64_t>& idx, std::int64_t lo, std::int64_t hi,
                 const std::string& what) {
    for (auto i : idx)
        if (i < lo || i >= hi)
            throw std::invalid_argument(what + ": index " + std::to_string(i) + " outside [" +
                                        std::to_string(lo) + ", " + std::to_string(hi) + ")");
}

std::vector<dexik::Pose> poses(const std::vector<double>& flat, std::size_t count,
                               const std::string& what) {
    need(flat.size(), 12 * count, what);
    std::vector<dexik::Pose> out(count);
    for (std::size_t k = 0; k < count; ++k) {
        std::copy(flat.begin() + 12 * k, flat.begin() + 12 * k + 9, out[k].R);
        std::copy(flat.begin() + 12 * k + 9, flat.begin() + 12 * k + 12, out[k].p);
    }
    return out;
}

dexik::SpatialTreeConsts tree_from(nb::dict d) {
    dexik::SpatialTreeConsts c;
    c.n_full = nb::cast<int>(d["n_full"]);
    c.n = nb::cast<int>(d["n"]);
    c.n_frames = nb::cast<int>(d["n_frames"]);
    const std::size_t nf = c.n_full, nfr = c.n_frames;
    c.parent = ivec(d["parent"]);
    c.revolute = ivec(d["revolute"]);
    c.O = dvec(d["O"]);
    c.OK = dvec(d["OK"]);
    c.OK2 = dvec(d["OK2"]);
    c.Ot = dvec(d["Ot"]);
    c.Oa = dvec(d["Oa"]);
    c.axis = dvec(d["axis"]);
    c.base = poses(dvec(d["base"]), 1, "base")[0];
    c.frame_parent = ivec(d["frame_parent"]);
    c.frame_offset = poses(dvec(d["frame_offset"]), nfr, "frame_offset");
    c.chain_ptr = ivec(d["chain_ptr"]);
    c.chain = ivec(d["chain"]);
    c.has_map = nb::cast<bool>(d["has_map"]);
    need(c.parent.size(), nf, "parent");
    need(c.revolute.size(), nf, "revolute");
    need(c.O.size(), 9 * nf, "O");
    need(c.OK.size(), 9 * nf, "OK");
    need(c.OK2.size(), 9 * nf, "OK2");
    need(c.Ot.size(), 3 * nf, "Ot");
    need(c.Oa.size(), 3 * nf, "Oa");
    need(c.axis.size(), 3 * nf, "axis");
    need(c.frame_parent.size(), nfr, "frame_parent");
    need(c.chain_ptr.size(), nfr + 1, "chain_ptr");
    for (std::size_t k = 0; k < nf; ++k)
        if (c.parent[k] < -1 || c.parent[k] >= static_cast<std::int64_t>(k))
            throw std::invalid_argument("parent: joint " + std::to_string(k) +
                                        " must have a parent before it (or -1)");
    check_index(c.frame_parent, -1, c.n_full, "frame_parent");
    if (c.chain_ptr[0] != 0) throw std::invalid_argument("chain_ptr must start at 0");
    for (std::size_t f = 0; f < nfr; ++f)
        if (c.chain_ptr[f + 1] < c.chain_ptr[f])
            throw std::invalid_argument("chain_ptr must not decrease");
    need(c.chain.size(), static_cast<std::size_t>(c.chain_ptr[nfr]), "chain");
    check_index(c.chain, 0, c.n_full, "chain");
    if (c.has_map) {
        c.map_ptr = ivec(d["map_ptr"]);
        c.map_col = ivec(d["map_col"]);
        c.map_val = dvec(d["map_val"]);
        c.map_off = dvec(d["map_off"]);
        need(c.map_ptr.size(), nf + 1, "map_ptr");
        need(c.map_off.size(), nf, "map_off");
        if (c.map_ptr[0] != 0) throw std::invalid_argument("map_ptr must start at 0");
        for (std::size_t j = 0; j < nf; ++j)
            if (c.map_ptr[j + 1] < c.map_ptr[j])
                throw std::invalid_argument("map_ptr must not decrease");
        need(c.map_col.size(), static_cast<std::size_t>(c.map_ptr[nf]), "map_col");
        need(c.map_val.size(), c.map_col.size(), "map_val");
        check_index(c.map_col, 0, c.n, "map_col");
    } else if (c.n != c.n_full) {
        throw std::invalid_argument("without a joint map n must equal n_full");
    }
    return c;
}

struct PySpatialTree {
    dexik::SpatialTreeConsts c;
    dexik::SpatialState s;
    explicit PySpatialTree(nb::dict d) : c(tree_from(d)) {}

    // out_T: (n_full + n_frames) 4 x 4 transforms; out_J: n_frames 6 x n Jacobians (may be empty)
    void evaluate(const CVec& q, DOut out_T, DOut out_J) {
        if (static_cast<int>(q.shape(0)) != c.n)
            throw std::invalid_argument("q has " + std::to_string(q.shape(0)) + " entries, the tree " +
                                        std::to_string(c.n) + " joints");
        const std::size_t nT = static_cast<std::size_t>(c.n_full + c.n_frames) * 16;
        const std::size_t nJ = static_cast<std::size_t>(c.n_frames) * 6 * c.n;
        if (out_T.shape(0) != nT)
            throw std::invalid_argument("out_T has " + std::to_string(out_T.shape(0)) +
                                        " entries, expected " + std::to_string(nT));
        if (out_J.shape(0) != nJ && out_J.shape(0) != 0)
            throw std::invalid_argument("out_J has " + std::to_string(out_J.shape(0)) +
                                        " entries, expected " + std::to_string(nJ) + " or 0");
        dexik::spatial_forward(c, q.data(), s);
        double* T = out_T.data();
        for (int k = 0; k < c.n_full; ++k) dexik::pose_to_matrix(s.joint[k], T + 16 * k);
        for (int f = 0; f < c.n_frames; ++f)
            dexik::pose_to_matrix(s.frame[f], T + 16 * (c.n_full + f));
        if (out_J.shape(0))
            for (int f = 0; f < c.n_frames; ++f)
                dexik::spatial_frame_jacobian(c, s, f, out_J.data() + static_cast<std::size_t>(f) * 6 * c.n);
    }
};

double num(nb::dict d, const char* k) { return nb::cast<double>(d[k]); }

struct PyFreeHandStep {
    dexik::FhStepConsts c;
    dexik::FhScratch scratch;
    std::string reason;
    std::size_t out_size = 0, iout_size = 0, buffer_size = 0;
    std::vector<std::int64_t> ibuf;  // fh_step's integer output, copied into step_into's buffer

    explicit PyFreeHandStep(nb::dict d) {
        c.n = nb::cast<int>(d["n"]);
        if (!d["tree"].is_none()) {
            c.tree = tree_from(nb::cast<nb::dict>(d["tree"]));
            c.has_tree = true;
            if (c.tree.n != c.n) throw std::invalid_argument("tree and step differ in n");
        }
        for (nb::handle h : nb::cast<nb::list>(d["tasks"])) {
            nb::dict t = nb::cast<nb::dict>(h);
            dexik::FhTask task;
            task.kind = nb::cast<int>(t["kind"]);
            task.bound = nb::cast<bool>(t["bound"]);
            task.dim = nb::cast<int>(t["dim"]);
            task.gain = num(t, "gain");
            task.sw = num(t, "sw");
            task.lower = num(t, "lower");
            task.upper = num(t, "upper");
            task.gamma = num(t, "gamma");
            task.ref = dvec(t["ref"]);
            if (!(task.sw > 0.0 && std::isfinite(task.sw)))
                throw std::invalid_argument("task: sqrt(weight) must be finite and > 0");
            switch (task.kind) {
                case dexik::kFramePosition:
                case dexik::kFrameOrientation:
                    if (!c.has_tree) throw std::invalid_argument("frame task without a tree");
                    task.frame = nb::cast<int>(t["frame"]);
                    task.planar = nb::cast<bool>(t["planar"]);
                    if (task.frame < 0 || task.frame >= c.tree.n_frames)
                        throw std::invalid_argument("frame task: frame index out of range");
                    if (task.kind == dexik::kFramePosition && task.dim != (task.planar ? 2 : 3))
                        throw std::invalid_argument("frame position: dim must be 2 planar, 3 spatial");
                    if (task.kind == dexik::kFrameOrientation &&
                        (task.dim != (task.planar ? 1 : 3) || task.ref.size() != (task.planar ? 1u : 9u)))
                        throw std::invalid_argument("frame orientation: dim/target do not match");
                    break;
                case dexik::kSelection:
                    task.idx = ivec(t["idx"]);
                    need(task.idx.size(), task.dim, "selection idx");
                    check_index(task.idx, 0, c.n, "selection idx");
                    break;
                case dexik::kRateBounds:
                    task.rb_lo = dvec(t["rb_lo"]);
                    task.rb_hi = dvec(t["rb_hi"]);
                    need(task.rb_lo.size(), c.n, "rate bounds lower");
                    need(task.rb_hi.size(), c.n, "rate bounds upper");
                    if (task.dim != c.n) throw std::invalid_argument("rate bounds: dim must be n");
                    break;
                default:
                    throw std::invalid_argument("task: unknown kind " + std::to_string(task.kind));
            }
            if (!task.bound && task.kind != dexik::kRateBounds && task.kind != dexik::kFrameOrientation &&
                task.ref.size() != 1 && static_cast<int>(task.ref.size()) != task.dim)
                throw std::invalid_argument("task: reference must have 1 or dim values");
            c.tasks.push_back(std::move(task));
        }
        for (nb::handle h : nb::cast<nb::list>(d["levels"])) {
            std::vector<int> level;
            for (nb::handle i : nb::cast<nb::list>(h)) {
                const int t = nb::cast<int>(i);
                if (t < 0 || t >= static_cast<int>(c.tasks.size()))
                    throw std::invalid_argument("level: task index out of range");
                level.push_back(t);
            }
            c.levels.push_back(std::move(level));
        }
        c.opt.damping = 0.0;
        c.opt.rank_tol = num(d, "rank_tol");
        c.opt.band = num(d, "band");
        c.opt.tolerance = num(d, "tolerance");
        c.opt.min_norm = nb::cast<bool>(d["min_norm"]);
        c.opt.unconstrained_first = nb::cast<bool>(d["unconstrained_first"]);
        c.opt.householder_levels = nb::cast<bool>(d["householder_levels"]);
        c.tolerance = c.opt.tolerance;
        out_size = dexik::fh_out_size(c);
        iout_size = dexik::fh_iout_size(c);
        buffer_size = out_size + iout_size + static_cast<std::size_t>(c.n) + 2;
        ibuf.assign(iout_size, 0);
    }

    void set_reference(int t, const CVec& ref) {
        if (t < 0 || t >= static_cast<int>(c.tasks.size()))
            throw std::invalid_argument("set_reference: task index out of range");
        dexik::FhTask& task = c.tasks[t];
        const std::size_t m = ref.shape(0);
        const bool ok = task.kind == dexik::kFrameOrientation
                            ? m == (task.planar ? 1u : 9u)
                            : (m == 1 || static_cast<int>(m) == task.dim);
        if (!ok)
            throw std::invalid_argument("set_reference: " + std::to_string(m) +
                                        " values do not fit the task");
        task.ref.assign(ref.data(), ref.data() + m);
    }

    int step(const CVec& x, double dt, DOut out, IOut iout) {
        if (static_cast<int>(x.shape(0)) != c.n)
            throw std::invalid_argument("x has " + std::to_string(x.shape(0)) + " entries, expected " +
                                        std::to_string(c.n));
        if (out.shape(0) != out_size || iout.shape(0) != iout_size)
            throw std::invalid_argument("output buffers have the wrong size");
        int code;
        {
            nb::gil_scoped_release release;
            code = dexik::fh_step(c, x.data(), dt, scratch, out.data(), iout.data(), reason);
        }
        return code;
    }

    // One step into one buffer of buffer_size doubles: fh_step's out, then its integer output
    // (as doubles: exact, all far below 2^53), a copy of x, the build and solve times. Returns the step
    // status (0 ok, 1 compromise, 2 relaxed) when solved, 3 for a non-finite row, 4 when the
    // cascade declined (see reason).
    int step_into(const CVec& x, double dt, DOut buf) {
        if (static_cast<int>(x.shape(0)) != c.n)
            throw std::invalid_argument("x has " + std::to_string(x.shape(0)) + " entries, expected " +
                                        std::to_string(c.n));
        if (buf.shape(0) != buffer_size)
            throw std::invalid_argument("output buffer has the wrong size");
        int code;
        {
            // the GIL is held: a step takes ~10 us, less than handing the GIL over and back
            // costs under load, and two threads stepping one object would share its scratch
            double* out = buf.data();
            code = dexik::fh_step(c, x.data(), dt, scratch, out, ibuf.data(), reason);
            if (code == 0) {
                double* io = out + out_size;
                for (std::size_t i = 0; i < iout_size; ++i) io[i] = static_cast<double>(ibuf[i]);
                double* xs = io + iout_size;
                std::copy(x.data(), x.data() + c.n, xs);
                xs[c.n] = scratch.build_seconds;
                xs[c.n + 1] = scratch.solve_seconds;
                code = static_cast<int>(ibuf[3]);
            } else {
                code += 2;
            }
        }
        return code;
    }
};

}  // namespace

// for grasp_bindings.cpp: the tree constants of a flat_tree dictionary
dexik::SpatialTreeConsts spatial_tree_from_dict(nb::dict d) { return tree_from(d); }

void bind_spatial(nb::module_& m) {
    nb::class_<PySpatialTree>(m, "SpatialTree",
                              "Spatial tree kinematics on constants flattened by Python "
                              "(dexik.kinematics.spatial_compiled)")
        .def(nb::init<nb::dict>(), "consts"_a)
        .def("evaluate", &PySpatialTree::evaluate, "q"_a, "out_T"_a, "out_J"_a,
             "Fill out_T with the joint then frame transforms and out_J with every frame's "
             "Jacobian at q");
    nb::class_<PyFreeHandStep>(m, "FreeHandStep",
                               "The free-hand HQP step on constants flattened by Python "
                               "(dexik.solvers.freehand_compiled)")
        .def(nb::init<nb::dict>(), "consts"_a)
        .def_ro("out_size", &PyFreeHandStep::out_size)
        .def_ro("iout_size", &PyFreeHandStep::iout_size)
        .def_ro("reason", &PyFreeHandStep::reason)
        .def_ro("buffer_size", &PyFreeHandStep::buffer_size)
        .def("step_into", &PyFreeHandStep::step_into, "x"_a, "dt"_a, "buffer"_a,
             "One step at x into one buffer (out, the integer output, x, build and solve times): "
             "the status 0-2 when solved, 3 a non-finite row, 4 declined (see reason)")
        .def_prop_rw(
            "shortcut_pass", [](const PyFreeHandStep& s) { return s.scratch.use_fast; },
            [](PyFreeHandStep& s, bool on) { s.scratch.use_fast = on; },
            "Whether a step without a QP takes the cascade's shortcut pass (False: every step "
            "by the full cascade; the same answers)")
        .def_prop_ro(
            "last_shortcut", [](const PyFreeHandStep& s) { return s.scratch.last_fast; },
            "Whether the last step's cascade was the shortcut pass")
        .def("set_reference", &PyFreeHandStep::set_reference, "task"_a, "ref"_a)
        .def("step", &PyFreeHandStep::step, "x"_a, "dt"_a, "out"_a, "iout"_a,
             "One step at x: 0 solved (out, iout filled), 1 a non-finite row, 2 declined "
             "(see reason)");
}
