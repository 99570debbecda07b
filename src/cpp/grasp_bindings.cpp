// Python bindings of the spatial grasp model (spatial_grasp.hpp) and its control step
// (grasp_step.hpp): dexik._core.SpatialGrasp and dexik._core.SpatialGraspStep, built on
// constants flattened by dexik.kinematics.grasp_compiled and dexik.solvers.grasp_compiled.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <array>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "bound_advance.hpp"
#include "grasp_step.hpp"
#include "spatial_grasp.hpp"

namespace nb = nanobind;
using namespace nb::literals;

// spatial_bindings.cpp: the tree constants of a flat_tree dictionary
dexik::SpatialTreeConsts spatial_tree_from_dict(nb::dict d);
// module.cpp: a task descriptor of dexik.solvers.fused (nv variables), a step plan's options, a
// step's buffer layout
dexik::TaskDesc parse_task_desc(nb::dict d, int nv);
dexik::StepOptions parse_step_options(nb::dict o);
nb::dict step_layout_dict(const dexik::StepLayout& L);

namespace {

using CVec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using DOut = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using I8Vec = nb::ndarray<std::int8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

void copy_exact(nb::dict d, const char* key, double* dst, std::size_t n) {
    const CVec v = nb::cast<CVec>(d[key]);
    if (v.shape(0) != n)
        throw std::invalid_argument(std::string("contact ") + key + ": " +
                                    std::to_string(v.shape(0)) + " values, expected " +
                                    std::to_string(n));
    std::copy(v.data(), v.data() + n, dst);
}

dexik::SpatialGraspConsts grasp_from(nb::dict d) {
    dexik::SpatialGraspConsts c;
    c.tree = spatial_tree_from_dict(nb::cast<nb::dict>(d["tree"]));
    c.n = nb::cast<int>(d["n"]);
    c.nv = nb::cast<int>(d["nv"]);
    if (c.n != c.tree.n) throw std::invalid_argument("n: the tree has another number of joints");
    if (c.nv < c.n) throw std::invalid_argument("nv below the number of joints");
    for (nb::handle h : nb::cast<nb::list>(d["contacts"])) {
        nb::dict k = nb::cast<nb::dict>(h);
        dexik::SpatialContactConsts s;
        s.frame = nb::cast<int>(k["frame"]);
        s.surface = nb::cast<int>(k["surface"]);
        s.radius = nb::cast<double>(k["radius"]);
        s.n_theta = nb::cast<int>(k["n_theta"]);
        s.n_xi = nb::cast<int>(k["n_xi"]);
        s.col = nb::cast<int>(k["col"]);
        copy_exact(k, "center", s.center, 3);
        copy_exact(k, "a", s.a, 3);
        copy_exact(k, "b", s.b, 3);
        copy_exact(k, "frame_R", s.frame_R, 9);
        copy_exact(k, "E", s.E, 9);
        copy_exact(k, "theta0", s.theta0, 3);
        copy_exact(k, "xi0", s.xi0, 2);
        if (s.frame < 0 || s.frame >= c.tree.n_frames)
            throw std::invalid_argument("contact frame outside the tree's frames");
        if (s.surface < dexik::kPlane || s.surface > dexik::kCylinder)
            throw std::invalid_argument("contact surface: 0 plane, 1 sphere, 2 cylinder");
        if (!(s.n_theta == 2 || s.n_theta == 3) || !(s.n_xi == 0 || s.n_xi == 2))
            throw std::invalid_argument("contact: n_theta 2 or 3, n_xi 0 or 2");
        if (s.col < c.n || s.col + s.n_theta + s.n_xi > c.nv)
            throw std::invalid_argument("contact columns outside the contact variables");
        c.contacts.push_back(s);
    }
    c.N = static_cast<int>(c.contacts.size());
    return c;
}

struct PySpatialGrasp {
    dexik::SpatialGraspConsts c;
    dexik::SpatialGraspEval e;
    std::size_t out_size = 0;

    explicit PySpatialGrasp(nb::dict d) : c(grasp_from(d)) {
        out_size = dexik::spatial_grasp_output_size(c);
    }

    std::string evaluate(const CVec& x, DOut out) {
        if (static_cast<int>(x.shape(0)) != c.nv)
            throw std::invalid_argument("x has " + std::to_string(x.shape(0)) +
                                        " entries, the grasp has " + std::to_string(c.nv) +
                                        " variables");
        if (out.shape(0) != out_size)
            throw std::invalid_argument("out has " + std::to_string(out.shape(0)) +
                                        " entries, expected " + std::to_string(out_size));
        std::string why;
        if (!dexik::spatial_grasp_evaluate(c, x.data(), e, why)) return why;
        dexik::spatial_grasp_output(c, e, out.data());
        return "";
    }

    std::string closure(const CVec& x, DOut out) {
        if (static_cast<int>(x.shape(0)) != c.nv)
            throw std::invalid_argument("x has " + std::to_string(x.shape(0)) +
                                        " entries, the grasp has " + std::to_string(c.nv) +
                                        " variables");
        const std::size_t want = static_cast<std::size_t>(c.N > 0 ? c.N - 1 : 0) * 6;
        if (out.shape(0) != want)
            throw std::invalid_argument("out has " + std::to_string(out.shape(0)) +
                                        " entries, expected " + std::to_string(want));
        std::string why;
        if (!dexik::spatial_grasp_evaluate(c, x.data(), e, why)) return why;
        dexik::spatial_grasp_closure(c, e, out.data());
        return "";
    }
};

struct PyGraspStep {
    std::unique_ptr<dexik::GraspStepPlan> plan;

    PyGraspStep(const PySpatialGrasp& grasp, nb::list tasks, int n_levels, nb::dict o,
                int pose_task, const CVec& K) {
        const dexik::StepOptions opt = parse_step_options(o);
        std::vector<dexik::TaskDesc> descs;
        for (nb::handle h : tasks)
            descs.push_back(parse_task_desc(nb::cast<nb::dict>(h), grasp.c.nv));
        plan = std::make_unique<dexik::GraspStepPlan>(
            grasp.c, std::move(descs), n_levels, opt, pose_task,
            std::vector<double>(K.data(), K.data() + K.shape(0)));
    }

    nb::dict layout() const { return step_layout_dict(plan->layout()); }

    bool step(const CVec& x, const CVec& pose_d, const CVec& v_d, double dt, bool commit,
              I8Vec states, DOut out) {
        if (static_cast<int>(x.shape(0)) != plan->n_variables())
            throw std::invalid_argument("x: wrong number of variables");
        if (pose_d.shape(0) != 12 || v_d.shape(0) != 6)
            throw std::invalid_argument("pose_d: 12 values (p, R row-major), v_d: 6 values");
        if (static_cast<int>(states.shape(0)) != plan->n_tasks())
            throw std::invalid_argument("states: one per task");
        if (out.shape(0) != plan->layout().size) throw std::invalid_argument("out: wrong size");
        return plan->step(x.data(), pose_d.data(), v_d.data(), dt, commit, states.data(),
                          out.data());
    }

    // dexik.simulate's per-run loop (bound_advance.hpp), the trajectory sample as 18 numbers
    // (p, R_d row-major, v, omega)
    void bind(I8Vec states, DOut out) { loop.bind(*plan, states, out); }

    int advance(const CVec& x, const std::array<double, 18>& sample, double dt, bool commit,
                DOut x_next) {
        return loop.advance(*plan, x, sample.data(), sample.data() + 12, dt, commit, x_next);
    }

    dexik_py::BoundAdvance<dexik::GraspStepPlan> loop;
};

}  // namespace

void bind_spatial_grasp(nb::module_& m) {
    nb::class_<PySpatialGrasp>(m, "SpatialGrasp",
                               "Spatial grasp evaluation on constants flattened by Python "
                               "(dexik.kinematics.grasp_compiled)")
        .def(nb::init<nb::dict>(), "consts"_a)
        .def_ro("out_size", &PySpatialGrasp::out_size)
        .def("evaluate", &PySpatialGrasp::evaluate, "x"_a, "out"_a,
             "Fill out (out_size doubles) with the evaluation at x; returns '' or why the "
             "state cannot be evaluated (out is then left as it was)")
        .def("closure", &PySpatialGrasp::closure, "x"_a, "out"_a,
             "Fill out (6 (N - 1) doubles) with the closure residuals at x; returns '' or why "
             "the state cannot be evaluated");
    nb::class_<PyGraspStep>(m, "SpatialGraspStep",
                            "One control step of a spatial grasp: model, built-in task rows, "
                            "HQP cascade or CLIK, reports (dexik.solvers.grasp_compiled)")
        .def(nb::init<const PySpatialGrasp&, nb::list, int, nb::dict, int, const CVec&>(),
             "grasp"_a, "tasks"_a, "n_levels"_a, "options"_a, "pose_task"_a, "K"_a)
        .def("layout", &PyGraspStep::layout, "Offsets of the output buffer's fields")
        .def("step", &PyGraspStep::step, "x"_a, "pose_d"_a, "v_d"_a, "dt"_a, "commit"_a,
             "states"_a, "out"_a,
             "One step into out; False when the Python path must take it (see reason)")
        .def("bind", &PyGraspStep::bind, "states"_a, "out"_a,
             "The threshold states and the output buffer of advance() (kept referenced)")
        .def("advance", &PyGraspStep::advance, "x"_a, "sample"_a, "dt"_a, "commit"_a,
             "x_next"_a,
             "step() on the bound buffers, the trajectory sample (18 numbers: p_d, R_d "
             "row-major, v_d, omega_d), and the Euler update x_next = x + dt velocity: 0 when "
             "the Python path must take the step (see reason), 1 done, 2 done with a "
             "non-finite x_next")
        .def_prop_ro("reason", [](const PyGraspStep& p) { return p.plan->reason(); });
}
