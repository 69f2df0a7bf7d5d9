ngarig_add_gtest(sim_virtual_bus_test MODULE sim LABELS unit
  SOURCES virtual_bus_test.cc
  LINKS ngarig_sim)
