#pragma once
// Presets shipped inside the executable (generated from presets/*.toml at build time).
#include <string>
#include <vector>

namespace tiltdem {

struct EmbeddedPreset {
  const char* name;
  const char* toml;
};

const std::vector<EmbeddedPreset>& embedded_presets();

}  // namespace tiltdem
