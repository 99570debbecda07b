// dexik.simulate's per-run loop on a step plan (dexik::StepPlan, dexik::GraspStepPlan): the
// threshold states and the output buffer bound once (bind()); each advance() is the plan's step()
// into that buffer and, on success, the explicit Euler update x_next = x + dt v. advance()
// returns 0 when the plan declined the step (its reason()), 1 when done, 2 when done but x_next
// has a non-finite entry.
#pragma once

#include <nanobind/ndarray.h>

#include <cstdint>
#include <stdexcept>

#include "step_plan.hpp"

namespace dexik_py {

template <class Plan>
class BoundAdvance {
public:
    using States = nanobind::ndarray<std::int8_t, nanobind::ndim<1>, nanobind::c_contig,
                                     nanobind::device::cpu>;
    using Buffer =
        nanobind::ndarray<double, nanobind::ndim<1>, nanobind::c_contig, nanobind::device::cpu>;
    using State = nanobind::ndarray<const double, nanobind::ndim<1>, nanobind::c_contig,
                                    nanobind::device::cpu>;

    void bind(const Plan& plan, States states, Buffer out) {
        if (static_cast<int>(states.shape(0)) != plan.n_tasks())
            throw std::invalid_argument("states: one per task");
        if (out.shape(0) != plan.layout().size) throw std::invalid_argument("out: wrong size");
        states_ = states;  // kept referenced: the Python arrays live as long as the binding
        out_ = out;
        bound_ = true;
    }

    int advance(Plan& plan, const State& x, const double* pose_d, const double* v_d, double dt,
                bool commit, Buffer x_next) {
        const int nv = plan.n_variables();
        if (static_cast<int>(x.shape(0)) != nv || static_cast<int>(x_next.shape(0)) != nv)
            throw std::invalid_argument("x, x_next: wrong number of variables");
        if (!bound_) throw std::invalid_argument("advance: bind() first");
        double* out = out_.data();
        if (!plan.step(x.data(), pose_d, v_d, dt, commit, states_.data(), out)) return 0;
        const bool finite =
            dexik::euler_update(x.data(), out + plan.layout().velocity, dt, nv, x_next.data());
        return finite ? 1 : 2;
    }

private:
    States states_;
    Buffer out_;
    bool bound_ = false;
};

}  // namespace dexik_py
