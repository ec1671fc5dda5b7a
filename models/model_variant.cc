#include "models/model_variant.h"

#include <fstream>
#include <stdexcept>

#include <fmt/format.h>
#include <toml++/toml.h>

namespace fastcal::models {

void WriteModelVariant(const std::string& model_toml, RingModel ring, const std::string& out_toml) {
  const ModelConfig c = LoadModelConfig(model_toml);  // validates and resolves the table paths
  toml::table root = toml::parse(c.text, model_toml);
  toml::table* geometry = root["geometry"].as_table();
  toml::table* ring_girder = root["ring_girder"].as_table();
  if (!geometry || !ring_girder) throw std::runtime_error(fmt::format("{}: [geometry] or [ring_girder] is not a table", model_toml));
  geometry->insert_or_assign("nodes", c.nodes_path);
  geometry->insert_or_assign("actuators", c.actuators_path);
  geometry->insert_or_assign("panels", c.panels_path);
  ring_girder->insert_or_assign("model", ring == RingModel::kFixed ? "fixed" : "frame");
  std::ofstream out(out_toml);
  out << "# variant of " << c.path << " written by fastcal (WriteModelVariant)\n" << root << "\n";
  if (!out) throw std::runtime_error(fmt::format("{}: cannot write the model variant", out_toml));
}

}  // namespace fastcal::models
