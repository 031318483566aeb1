#pragma once

// The engine options of the shipped models, catalog and keypoints (assets/), smallest:
// one worker and one instance of each network. For tests and fuzzers that need a real
// Engine without a server process. Needs VTON_SOURCE_DIR.
#include "server/engine.h"

namespace vton::server::testing {

inline EngineOptions ShippedEngineOptions() {
  EngineOptions o;
  o.detector_model = VTON_SOURCE_DIR "/assets/models/detector.onnx";
  o.classifier_model = VTON_SOURCE_DIR "/assets/models/classifier.onnx";
  o.keypointloc_model = VTON_SOURCE_DIR "/assets/models/keypointloc.onnx";
  o.keypoints = VTON_SOURCE_DIR "/assets/keypoints/canonical_shoe_40.json";
  o.catalog = VTON_SOURCE_DIR "/assets/shoes/catalog.json";
  o.workers = 1;
  o.keypointloc_instances = o.classifier_instances = o.detector_instances = 1;
  return o;
}

}  // namespace vton::server::testing
