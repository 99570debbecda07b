// One control step of a spatial grasp (see grasp_step.hpp; the Python reference is
// dexik.tasks.object_pose.ObjectPoseTask.rows on the spatial model, then the fused step's
// assembly, resolution and reports).
#include "grasp_step.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>

#include "freehand_step.hpp"  // rotation_log (dexik.spatial.rotation_log)

namespace dexik {
namespace {

constexpr int kPerTask = 8;  // step_plan.hpp: the slots of a task

// An empty planar model of nv variables: every model-dependent row is this plan's own.
PlanarGraspConsts empty_planar(int nv) {
    PlanarGraspConsts p;
    p.nv = nv;
    p.b_ptr.assign(1, 0);
    return p;
}

}  // namespace

GraspStepPlan::GraspStepPlan(SpatialGraspConsts grasp, std::vector<TaskDesc> tasks, int n_levels,
                             StepOptions opt, int pose_task, std::vector<double> K)
    : grasp_(std::move(grasp)),
      plan_(empty_planar(grasp_.nv), tasks, n_levels, opt),
      pose_task_(pose_task),
      K_(std::move(K)) {
    if (pose_task_ >= static_cast<int>(tasks.size()))
        throw std::invalid_argument("object pose: task index outside the tasks");
    if (pose_task_ >= 0) {
        const TaskDesc& d = tasks[pose_task_];
        if (d.type != TaskType::External || !d.equality || d.m != 6 * grasp_.N)
            throw std::invalid_argument(
                "object pose: an external equality task of 6 rows per contact expected");
        if (K_.size() != 1 && K_.size() != 6)
            throw std::invalid_argument("object pose: K has 1 or 6 values");
        pose_rows_ = d.m;
    }
    if (static_cast<int>(grasp_.contacts.size()) != grasp_.N)
        throw std::invalid_argument("spatial grasp: one contact description per contact");
}

bool GraspStepPlan::step(const double* x, const double* pose_d, const double* v_d, double dt,
                         bool commit, std::int8_t* states, double* out) {
    const auto t0 = std::chrono::steady_clock::now();
    reason_.clear();
    const StepLayout& lay = plan_.layout();
    const int nv = grasp_.nv, N = grasp_.N;
    double* slots = nullptr;
    double err_norm = 0.0, mean_norm = 0.0, max_norm = 0.0;
    // the model at every step, as the Python path evaluates it (and raises or warns) whether a
    // task reads it or not
    if (!spatial_grasp_evaluate(grasp_, x, eval_, reason_)) return false;
    if (pose_task_ >= 0) {
        double* J = out + lay.task_rows[pose_task_];
        double* v1 = J + static_cast<std::size_t>(pose_rows_) * nv;
        double* v2 = v1 + pose_rows_;
        double* err = v2 + pose_rows_;
        std::copy(eval_.J.begin(), eval_.J.end(), J);
        const double* p_d = pose_d;
        const double* R_d = pose_d + 3;
        double ee = 0.0, sum_norm = 0.0;
        for (int i = 0; i < N; ++i) {
            const double* Ro = &eval_.R_o[9 * i];
            const double* oo = &eval_.o_o[3 * i];
            const double* r = &eval_.r[3 * i];
            double M[9], e[6];
            for (int a = 0; a < 3; ++a)  // R_d R_o^T
                for (int b = 0; b < 3; ++b)
                    M[3 * a + b] = R_d[3 * a] * Ro[3 * b] + R_d[3 * a + 1] * Ro[3 * b + 1] +
                                   R_d[3 * a + 2] * Ro[3 * b + 2];
            for (int a = 0; a < 3; ++a) e[a] = p_d[a] - oo[a];
            rotation_log(M, e + 3);
            double s = 0.0, ke[6];
            for (int a = 0; a < 6; ++a) {
                s += e[a] * e[a];
                ke[a] = (K_.size() == 1 ? K_[0] : K_[a]) * e[a];
            }
            const double nrm = std::sqrt(s);
            sum_norm += nrm;
            if (i == 0 || nrm > max_norm) max_norm = nrm;
            ee += s;
            // G^T w = [w_lin - S(r) w_ang; w_ang], -S(r) w = w x r
            auto gt = [&](const double* w, double* o) {
                o[0] = w[0] + (r[2] * w[4] - r[1] * w[5]);
                o[1] = w[1] + (r[0] * w[5] - r[2] * w[3]);
                o[2] = w[2] + (r[1] * w[3] - r[0] * w[4]);
                o[3] = w[3];
                o[4] = w[4];
                o[5] = w[5];
            };
            double ff[6], fb[6];
            gt(v_d, ff);
            gt(ke, fb);
            for (int a = 0; a < 6; ++a) {
                v1[6 * i + a] = ff[a] + fb[a];
                v2[6 * i + a] = fb[a];
                err[6 * i + a] = e[a];
            }
        }
        err_norm = std::sqrt(ee);
        mean_norm = sum_norm / N;
        slots = out + lay.tasks + static_cast<std::size_t>(kPerTask) * pose_task_;
        slots[0] = 1.0;  // gain (TaskRows' default), active, activation, weight
        slots[1] = 1.0;
        slots[2] = 1.0;
        slots[3] = 1.0;
    }
    const double model_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!plan_.step(x, pose_d, v_d, dt, commit, states, out)) {
        reason_ = plan_.reason();
        return false;
    }
    if (slots != nullptr) {
        slots[4] = err_norm;
        slots[5] = mean_norm;
        slots[6] = max_norm;
    }
    out[lay.header + 6] += model_seconds;  // build: the model and the pose rows too
    return true;
}

}  // namespace dexik
