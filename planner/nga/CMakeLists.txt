# ngarig_nga: mega-surfaces, facing couples, the quadratic criterion, positioning, confining.
ngarig_module(ngarig_nga
  SOURCES
    src/nga_options.cc
  PUBLIC_LINKS
    Eigen3::Eigen
  PRIVATE_LINKS
    spdlog::spdlog)
