#pragma once

#include <memory>

#include "absl/status/statusor.h"
#include "core/inference/detector.h"
#include "core/inference/keypointloc.h"
#include "core/inference/onnx_model.h"
#include "core/inference/side_classifier.h"

namespace vton::core::inference {

// The pipeline's three networks: which files, on which backend, with which options.
struct NetworksOptions {
  OnnxModelOptions detector_model, classifier_model, keypointloc_model;
  DetectorOptions detector;
  SideClassifierOptions classifier;
  KeyPointLocOptions keypointloc;
  absl::Status Validate() const;
};

// One instance of each, for one thread (FramePipeline, vton-eval). A server loads several
// instances of each network, each owned by its batcher's thread (server/engine.cc), with
// the same Create functions.
struct Networks {
  std::unique_ptr<ShoeDetector> detector;
  std::unique_ptr<SideClassifier> classifier;
  std::unique_ptr<KeyPointLoc> keypointloc;
};

// Loads the three; the error is the first network's that fails (naming it and its file).
absl::StatusOr<Networks> LoadNetworks(const NetworksOptions& options);

}  // namespace vton::core::inference
