# The paper's experiment in a complex dynamic environment: first-order Markov gyro drift,
# scale-factor errors, angular vibration bursts, wing flexure and master latency (the values
# under "complex" in paper.yaml), the effects a nominal Kalman filter does not model.
extends: paper
name: paper_complex
description: Paper-grade sensors plus Markov drift, scale factors, vibration, flexure, latency
complex:
  enabled: true
