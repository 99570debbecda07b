# The case study resolved by the transpose-based CLIK (eq. 12): xdot = J~^T G^T K e, no
# pseudo-inverse and no feed-forward (the paper proves stability for v_d = 0), so it lags the
# moving reference. Explicit Euler of it is stable only for dt K sigma_max(J)^2 < 2 (sigma_max ~ 3):
# K = 100 diverges at dt = 1 ms, so this file uses K = 50.
name: bar_clik_transpose
description: Bimanual bar, transpose CLIK (eq. 12), main task only

include: parts/bar.yaml  # the case study: grasp, object path, time grid, signals, figures

levels:
  - name: main
    tasks:
      - {type: object_pose, gain: 50.0}

resolution:
  method: clik
  inverse: transpose
  priority: augmented
