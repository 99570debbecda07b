// One control step of a spatial grasp in one call (dexik.solvers.grasp_compiled): the spatial
// grasp model (spatial_grasp.hpp), the rows of the 6-D object pose task (eq. 10 stacked over the
// fingers, centralized), the rows of the other built-in tasks (task_rows.hpp: they read only x
// and dt), their assembly into priority levels, the resolution (the HQP cascade or the CLIK
// augmented projection of eq. 13) and the reports, into the flat buffer of step_plan.hpp.
//
// The assembly, the resolution and the reports are the fused planar step's own: a StepPlan
// whose planar model is empty (no contacts, nv variables), to which the object pose rows are a
// task computed by the caller (TaskType::External: the rows and the slots gain, active,
// activation and weight written before StepPlan::step), here by this plan. Its object pose
// rows, per finger i:
//
//   e_i = [p_d - o_o,i ; log(R_d R_o,i^T)],   target = G_i^T v_d + G_i^T (K e_i),
//
// v1 the target, v2 the feedback G_i^T K e_i, err e_i; the task's slots then get ||e|| and the
// mean and max over the fingers of ||e_i|| (ObjectPoseTask.rows' info). The model is evaluated
// at every step, with or without an object pose task (the Python path evaluates it, and raises
// or warns where spatial_grasp_evaluate refuses the state: the step is then declined).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "spatial_grasp.hpp"
#include "step_plan.hpp"

namespace dexik {

class GraspStepPlan {
public:
    // tasks: the descriptors of task_rows.hpp, the object pose task (if any, index pose_task,
    // -1: none) as an External task of 6 N rows; K its gain (1 or 6 values).
    GraspStepPlan(SpatialGraspConsts grasp, std::vector<TaskDesc> tasks, int n_levels,
                  StepOptions opt, int pose_task, std::vector<double> K);

    const StepLayout& layout() const { return plan_.layout(); }
    int n_variables() const { return grasp_.nv; }
    int n_tasks() const { return plan_.n_tasks(); }

    // One step at x with the trajectory sample pose_d (12: the position, then R_d row-major)
    // and v_d (6: [v; omega]); as StepPlan::step otherwise (false: the Python path takes it).
    bool step(const double* x, const double* pose_d, const double* v_d, double dt, bool commit,
              std::int8_t* states, double* out);
    const std::string& reason() const { return reason_; }

private:
    SpatialGraspConsts grasp_;
    StepPlan plan_;
    int pose_task_;
    std::vector<double> K_;
    int pose_rows_ = 0;
    SpatialGraspEval eval_;
    std::string reason_;
};

}  // namespace dexik
