# The paper's bimanual bar case study (docs/case_study.md), main task only:
# minimum-norm pseudo-inverse CLIK (eq. 10) of the four fingers' closure equations, K = 100 I.
# Without secondary tasks q3 passes pi/2 and tips 1 and 3 cross (Figs. 7, 8: dashed lines).
name: bar_clik_primary
description: Bimanual bar, CLIK pseudo-inverse, main task only

include: parts/bar.yaml  # the case study: grasp, object path, time grid, signals, figures

levels:
  - name: main
    tasks:
      - {type: object_pose, gain: 100.0}

resolution:
  method: clik
  inverse: pinv
  priority: augmented
