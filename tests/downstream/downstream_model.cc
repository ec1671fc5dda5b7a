// A program built against the installed full toolchain (fastcal::fastcal): reads the
// default model's file (models::DefaultModelPath(): $FASTCAL_MODEL_DIR for a program
// that is not the installed fastcal) and prints its name and actuator count.
// Exit 0 on success, 1 on an error (message on stderr).
#include "models/model_config.h"
#include "models/reflector_model.h"

#include <cstdio>
#include <exception>

int main() {
  try {
    const fastcal::models::ModelConfig c = fastcal::models::LoadModelConfig(fastcal::models::DefaultModelPath());
    std::printf("model %s\n", c.name.c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "downstream_model: %s\n", e.what());
    return 1;
  }
}
