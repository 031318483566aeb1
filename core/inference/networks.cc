#include "core/inference/networks.h"

namespace vton::core::inference {

absl::Status NetworksOptions::Validate() const {
  if (absl::Status s = detector.Validate(); !s.ok()) return s;
  return keypointloc.Validate();
}

absl::StatusOr<Networks> LoadNetworks(const NetworksOptions& options) {
  Networks n;
  auto det = ShoeDetector::Create(options.detector_model, options.detector);
  if (!det.ok()) return det.status();
  auto cls = SideClassifier::Create(options.classifier_model, options.classifier);
  if (!cls.ok()) return cls.status();
  auto kpl = KeyPointLoc::Create(options.keypointloc_model, options.keypointloc);
  if (!kpl.ok()) return kpl.status();
  n.detector = std::move(*det);
  n.classifier = std::move(*cls);
  n.keypointloc = std::move(*kpl);
  return n;
}

}  // namespace vton::core::inference
