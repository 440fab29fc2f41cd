# The paper's nominal experiment with an exact master reference: what the aligner reaches when
# the master's own errors (0.02 deg/h, 0.05 mg) are taken out, the set-up PSINS-style
# simulations of transfer alignment use. Compare with paper.yaml to see the master's share.
extends: paper
name: paper_ideal_master
description: Paper-grade slave, exact master navigation solution
master_nav: truth
