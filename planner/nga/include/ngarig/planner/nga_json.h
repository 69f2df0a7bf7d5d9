#pragma once
// axes.json: the planner's panel as a versioned file ("format": "ngarig-axes", "version": 1),
// documented by docs/axes.schema.json and docs/nga.md.
#include <filesystem>
#include <string>

#include "ngarig/planner/nga.h"

namespace ngarig::planner {

inline constexpr int kAxesFormatVersion = 1;

struct AxesJsonContext {
  std::string generator;    // e.g. "ngarig 0.1.0"
  std::string mesh_path;    // the mesh file planned (empty if none)
  std::string session;      // the session folder (empty if none)
  std::string mesh_unit = "m";  // unit of the mesh file ("m" or "mm"); the file itself is in metres
};

// The JSON text (2-space indented).
std::string AxesToJson(const NgaResult& result, const NgaOptions& options, const AxesJsonContext& context);
// Writes it; throws std::runtime_error naming the path when it cannot.
void WriteAxesJson(const std::filesystem::path& path, const NgaResult& result, const NgaOptions& options,
                   const AxesJsonContext& context);

}  // namespace ngarig::planner
