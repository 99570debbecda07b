# The case study resolved by a hierarchical QP (docs/case_study.md, "The hierarchical-QP
# version"): a top level of hard rate bounds (|rate| <= 0.5 for every joint and contact variable:
# without them the strict centering task asks contacts 1 and 3 for several m/s at t = 0 and
# explicit Euler loses the closure), the main task, then task (a) as the hard inequality
# q3 <= pi/2 and task (b) as d13 = xi3 - xi1 >= 0.3, both velocity dampers (gamma = 0.5), then
# task (c) as the lowest equality; the solver adds a minimum-norm regularization.
# Priorities are the order of 'levels': the inequalities may also be put above the main task.
name: bar_hqp
description: Bimanual bar, hierarchical QP with hard inequalities q3 <= pi/2 and d13 >= 0.3

include: parts/bar.yaml  # the case study: grasp, object path, time grid, signals, figures

levels:
  - name: hard
    tasks:
      - {type: rate_bounds, limit: 0.5}
  - name: main
    tasks:
      - {type: object_pose, gain: 100.0}
  - name: limits
    tasks:
      - {type: joint_limit, name: a_joint_limit, variable: qA3, mode: bound, upper: pi/2, gamma: 0.5}
      - {type: contact_distance, name: b_collision, contacts: ["1", "3"], mode: bound, lower: 0.3, gamma: 0.5}
  - name: centering
    tasks:
      - type: centering
        name: c_centering
        contacts: ["1", "3"]
        about: ["2", "4"]
        gain: {law: saturating, scale: 10.0, width: 0.2}

resolution:
  method: hqp
  backend: default
