// libFuzzer target: the mesh loaders (planner/mesh: PLY ascii/binary, OBJ, STL ascii/binary, OFF) must
// never crash, hang or read out of bounds on any input; what they accept must be a valid mesh
// (Validate() passes) that the topology utilities and the planner's preparation handle.
// Every input goes through all four parsers (the seed corpus holds small files of each format);
// NGARIG_FUZZ_MESH_FORMATS=ply,obj,stl,off (any subset) limits them, to look past a known crash.
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <string>

#include "ngarig/planner/mesh.h"
#include "ngarig/planner/mesh_io.h"
#include "ngarig/planner/nga.h"

namespace {

void Check(const ngarig::planner::TriangleMesh& m) {
  m.Validate();  // throws on an index out of range: a loader bug
  (void)ngarig::planner::AnalyzeTopology(m);
  (void)ngarig::planner::BoundingBox(m);
  try {
    ngarig::planner::NgaOptions o;
    o.max_edge_m = 0;  // no splitting: keep each run short
    (void)ngarig::planner::PrepareMesh(m, o);
  } catch (const ngarig::planner::NgaInputError&) {
  }
}

template <class F>
void Try(F parse) {
  ngarig::planner::TriangleMesh m;
  try {
    m = parse();
  } catch (const ngarig::planner::MeshFormatError&) {
    return;  // a clear rejection is fine
  }
  Check(m);
}

}  // namespace

bool g_ply = true, g_obj = true, g_stl = true, g_off = true;

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  spdlog::set_level(spdlog::level::off);  // PrepareMesh warns about every open mesh
  if (const char* f = std::getenv("NGARIG_FUZZ_MESH_FORMATS")) {
    const std::string s(f);
    g_ply = s.find("ply") != std::string::npos;
    g_obj = s.find("obj") != std::string::npos;
    g_stl = s.find("stl") != std::string::npos;
    g_off = s.find("off") != std::string::npos;
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size > (1u << 16)) return 0;
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  using namespace ngarig::planner;
  if (g_ply) Try([&] { return ParsePly(bytes, "<fuzz.ply>"); });
  if (g_obj) Try([&] { return ParseObj(bytes, "<fuzz.obj>"); });
  if (g_stl) Try([&] { return ParseStl(bytes, "<fuzz.stl>", true); });
  if (g_off) Try([&] { return ParseOff(bytes, "<fuzz.off>"); });
  return 0;
}
