# The paper's bimanual bar case study (docs/case_study.md) with the three secondary tasks
# a > b > c resolved by the augmented projection method (eq. 13): the projector of each task uses
# the Jacobians of the tasks above it that are active (gain > 0). Figs. 6-9, solid lines.
name: bar_clik_secondary
description: Bimanual bar, CLIK pseudo-inverse with secondary tasks a > b > c (augmented projection, eq. 13)

include: parts/bar.yaml  # the case study: grasp, object path, time grid, signals, figures

levels:
  - name: main
    tasks:
      - {type: object_pose, gain: 100.0}
  - name: a
    tasks:
      # a. joint limit: active when q3 > q_on = pi/2 - 0.10, k_a = 10 S((q3 - q_on)/0.08)
      - type: joint_limit
        name: a_joint_limit
        variable: qA3
        reference: pi/2 - 0.10
        gain: {law: smooth_step, scale: 10.0, start: pi/2 - 0.10, width: 0.08}
  - name: b
    tasks:
      # b. collision avoidance: d = |xi3 - xi1| towards 0.40 when d < 0.40, k_b = 20 S((0.40 - d)/0.10)
      - type: contact_distance
        name: b_collision
        contacts: ["1", "3"]
        absolute: true
        reference: 0.40
        gain: {law: smooth_step, scale: 20.0, start: 0.40, width: 0.10, direction: below}
  - name: c
    tasks:
      # c. grasp quality: xi1, xi3 towards x_m = (xi2 + xi4)/2, k_c = 10 min(1, ||e||/0.2)
      - type: centering
        name: c_centering
        contacts: ["1", "3"]
        about: ["2", "4"]
        gain: {law: saturating, scale: 10.0, width: 0.2}

resolution:
  method: clik
  inverse: pinv
  priority: augmented
  # the projector of a fading task is blended by its gain law's shape k/scale: task b enters
  # the projector of c continuously as its gain leaves 0 at d = 0.40 (with "binary" it switches
  # on and off every few steps there, and dt = 10 ms and 1 ms disagree by 1.5e-2; see README)
  activation: continuous
