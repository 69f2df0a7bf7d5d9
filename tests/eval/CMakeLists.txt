# The reconstruction suite (issue #16): a subset of objects x materials on the simulated rig with the
# properties every case must hold; the targets printed per case (~3 min on 2 cores).
ngarig_add_gtest(eval_reconstruction_suite_test MODULE eval LABELS integration TIMEOUT 900
  SOURCES reconstruction_suite_test.cc
  LINKS ngarig_eval fmt::fmt)
