ngarig_add_gtest(acquisition_scan_options_test MODULE acquisition LABELS unit
  SOURCES scan_options_test.cc
  LINKS ngarig_acquisition)
