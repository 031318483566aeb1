#include "server/session_config.h"

#include <cmath>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace vton::server {
namespace {

absl::Status Bad(const std::string& field, const std::string& value, const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat("config.", field, " = ", value, ": ", why));
}

std::string Num(double v) { return std::isfinite(v) ? absl::StrCat(v) : (std::isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf")); }

absl::Status CheckOneEuro(const std::string& field, const v1::OneEuroOptions& o) {
  for (auto [name, v] : {std::pair{"min_cutoff", o.min_cutoff()}, {"beta", o.beta()}, {"d_cutoff", o.d_cutoff()}}) {
    if (!std::isfinite(v) || v < 0 || v > 1e6) {
      return Bad(absl::StrCat(field, ".", name), Num(v), "must be finite and in [0, 1e6]");
    }
  }
  return absl::OkStatus();
}

// Unset (all zero) 1-euro options keep the server's; a set one must have a cutoff.
void ApplyOneEuro(const v1::OneEuroOptions& o, core::temporal::OneEuroOptions* out) {
  if (o.min_cutoff() == 0 && o.beta() == 0 && o.d_cutoff() == 0) return;
  if (o.min_cutoff() > 0) out->min_cutoff = o.min_cutoff();
  out->beta = o.beta();
  if (o.d_cutoff() > 0) out->d_cutoff = o.d_cutoff();
}

void FillOneEuro(const core::temporal::OneEuroOptions& o, v1::OneEuroOptions* out) {
  out->set_min_cutoff(o.min_cutoff);
  out->set_beta(o.beta);
  out->set_d_cutoff(o.d_cutoff);
}

}  // namespace

namespace {

// The sections of ValidateSessionConfig, in the order it checks them. Each names the
// field and the value it refuses, and fills its part of the setup.

// Strings are bounded: they are logged and echoed back (client_name), or compared.
absl::Status CheckStrings(const v1::SessionConfig& config) {
  for (auto [name, value, most] : {std::tuple{"client_name", &config.client_name(), kMaxClientNameBytes},
                                   {"auth_token", &config.auth_token(), kMaxTokenBytes},
                                   {"shoe_asset_id", &config.shoe_asset_id(), kMaxNameBytes},
                                   {"shoe_variant", &config.shoe_variant(), kMaxNameBytes}}) {
    if (value->size() > most) {
      return absl::InvalidArgumentError(absl::StrCat("config.", name, " is ", value->size(), " bytes: at most ", most));
    }
  }
  return absl::OkStatus();
}

// The frame's size, within the server's limits.
absl::Status CheckFrameSize(const v1::SessionConfig& config, const FrameLimits& limits) {
  const int64_t w = config.frame_width(), h = config.frame_height();
  for (auto [name, v] : {std::pair{"frame_width", w}, {"frame_height", h}}) {
    if (v < limits.min_frame_side || v > limits.max_frame_side) {
      return Bad(name, absl::StrCat(v), absl::StrCat("must be ", limits.min_frame_side, "..", limits.max_frame_side));
    }
  }
  if (w * h > limits.max_frame_pixels) {
    return absl::InvalidArgumentError(absl::StrCat("config.frame_width x frame_height = ", w, " x ", h, " = ", w * h,
                                                   " pixels: over the server's limit of ", limits.max_frame_pixels));
  }
  return absl::OkStatus();
}

// The camera, from its intrinsics or a horizontal field of view; the effective config
// always carries intrinsics.
absl::Status SetCamera(const v1::SessionConfig& config, SessionSetup* s) {
  const int64_t w = config.frame_width(), h = config.frame_height();
  switch (config.camera_case()) {
    case v1::SessionConfig::kIntrinsics: {
      const auto& k = config.intrinsics();
      // The low bound is what a 170-degree horizontal FOV (the widest the FOV form takes)
      // gives on this frame's width, so that both forms accept the same cameras (a
      // portrait phone frame's focal length is small beside its height).
      const double lo = 0.04 * w, hi = 50.0 * std::max(w, h);
      for (auto [name, v] : {std::pair{"fx", k.fx()}, {"fy", k.fy()}}) {
        if (!std::isfinite(v) || v < lo || v > hi) {
          return Bad(absl::StrCat("intrinsics.", name), Num(v),
                     absl::StrCat("must be a focal length in pixels, ", lo, "..", hi, " for a ", w, "x", h, " frame"));
        }
      }
      for (auto [name, v, size] : {std::tuple{"cx", k.cx(), w}, {"cy", k.cy(), h}}) {
        if (!std::isfinite(v) || v < -0.5 * size || v > 1.5 * size) {
          return Bad(absl::StrCat("intrinsics.", name), Num(v),
                     absl::StrCat("must be a principal point near the frame (", -0.5 * size, "..", 1.5 * size, ")"));
        }
      }
      s->intrinsics = {k.fx(), k.fy(), k.cx(), k.cy(), static_cast<int>(w), static_cast<int>(h)};
      break;
    }
    case v1::SessionConfig::kHorizontalFovDeg: {
      const double fov = config.horizontal_fov_deg();
      if (!std::isfinite(fov) || fov < 10 || fov > 170) {
        return Bad("horizontal_fov_deg", Num(fov), "must be 10..170 degrees");
      }
      auto k = core::geometry::Intrinsics::FromHorizontalFov(fov, w, h);
      if (!k.ok()) return Bad("horizontal_fov_deg", Num(fov), std::string(k.status().message()));
      s->intrinsics = *k;
      break;
    }
    default:
      return absl::InvalidArgumentError("config.camera: neither intrinsics nor horizontal_fov_deg is set");
  }
  if (absl::Status st = s->intrinsics.Validate(); !st.ok()) return Bad("intrinsics", "", std::string(st.message()));
  auto* ek = s->effective.mutable_intrinsics();
  ek->set_fx(s->intrinsics.fx);
  ek->set_fy(s->intrinsics.fy);
  ek->set_cx(s->intrinsics.cx);
  ek->set_cy(s->intrinsics.cy);
  return absl::OkStatus();
}

// Outputs: nothing asked for means poses (a session that asks for nothing gets nothing).
absl::Status SetOutputs(SessionSetup* s) {
  v1::OutputOptions* out = s->effective.mutable_outputs();
  if (!out->pose() && !out->keypoints() && !out->leg_mask() && !out->rendered_frame()) out->set_pose(true);
  if (!v1::MaskEncoding_IsValid(out->mask_encoding())) {
    return Bad("outputs.mask_encoding", absl::StrCat(out->mask_encoding()), "unknown encoding (RLE = 1, PNG = 2)");
  }
  if (out->mask_encoding() == v1::MASK_ENCODING_UNSPECIFIED) out->set_mask_encoding(v1::MASK_ENCODING_RLE);
  return absl::OkStatus();
}

// The catalog shoe: needed to render; otherwise checked if named.
absl::Status SetCatalogShoe(const v1::SessionConfig& config, const std::vector<render::CatalogEntry>& catalog,
                            bool render_available, SessionSetup* s) {
  const bool rendered = s->effective.outputs().rendered_frame();
  if (!rendered && config.shoe_asset_id().empty()) return absl::OkStatus();
  if (rendered && !render_available) {
    return absl::FailedPreconditionError(
        "config.outputs.rendered_frame = true: this server has no renderer (started with --render=false or EGL failed)");
  }
  std::string id = config.shoe_asset_id();
  if (id.empty()) {
    if (catalog.empty()) return absl::FailedPreconditionError("config.shoe_asset_id is empty and the catalog is empty");
    id = catalog.front().id;
  }
  const render::CatalogEntry* entry = nullptr;
  std::vector<std::string> ids;
  for (const auto& e : catalog) {
    ids.push_back(e.id);
    if (e.id == id) entry = &e;
  }
  if (!entry) {
    return absl::NotFoundError(absl::StrCat("config.shoe_asset_id = '", id, "': not in the catalog (",
                                            absl::StrJoin(ids, ", "), "; see ListAssets)"));
  }
  std::string variant = config.shoe_variant().empty() ? entry->default_variant : config.shoe_variant();
  if (!variant.empty() && entry->VariantIndex(variant) < 0) {
    std::vector<std::string> vs;
    for (const auto& v : entry->variants) vs.push_back(v.id);
    return absl::NotFoundError(absl::StrCat("config.shoe_variant = '", variant, "': asset '", id, "' has ",
                                            vs.empty() ? "no variants" : absl::StrJoin(vs, ", ")));
  }
  s->asset_id = id;
  s->variant = variant;
  s->effective.set_shoe_asset_id(id);
  s->effective.set_shoe_variant(variant);
  return absl::OkStatus();
}

// The server-rendered frame's size and JPEG quality (the frame's size by default).
absl::Status SetRender(const v1::SessionConfig& config, const FrameLimits& limits, SessionSetup* s) {
  const auto& r = config.render();
  if (r.jpeg_quality() > 100) return Bad("render.jpeg_quality", absl::StrCat(r.jpeg_quality()), "must be 1..100 (0 = 85)");
  s->jpeg_quality = r.jpeg_quality() ? static_cast<int>(r.jpeg_quality()) : 85;
  if ((r.width() == 0) != (r.height() == 0)) {
    return Bad("render.width x height", absl::StrCat(r.width(), " x ", r.height()), "set both or neither");
  }
  s->render_width = r.width() ? static_cast<int>(r.width()) : static_cast<int>(config.frame_width());
  s->render_height = r.height() ? static_cast<int>(r.height()) : static_cast<int>(config.frame_height());
  if (static_cast<int64_t>(s->render_width) * s->render_height > limits.max_frame_pixels ||
      s->render_width < limits.min_frame_side || s->render_height < limits.min_frame_side) {
    return Bad("render.width x height", absl::StrCat(s->render_width, " x ", s->render_height),
               absl::StrCat("each side at least ", limits.min_frame_side, ", at most ", limits.max_frame_pixels,
                            " pixels"));
  }
  auto* er = s->effective.mutable_render();
  er->set_width(s->render_width);
  er->set_height(s->render_height);
  er->set_jpeg_quality(s->jpeg_quality);
  return absl::OkStatus();
}

// The policy: the server's, with the session's shoes and smoothing.
absl::Status SetPolicy(const v1::SessionConfig& config, const core::pipeline::SessionPolicy& base, SessionSetup* s) {
  s->policy = base;
  if (config.max_shoes() > 4) return Bad("max_shoes", absl::StrCat(config.max_shoes()), "must be 1..4 (0 = 2)");
  s->policy.max_shoes = config.max_shoes() ? static_cast<int>(config.max_shoes()) : 2;
  s->effective.set_max_shoes(s->policy.max_shoes);
  const auto& sm = config.smoothing();
  auto& tr = s->policy.tracker;
  if (sm.box_window() > 64) return Bad("smoothing.box_window", absl::StrCat(sm.box_window()), "must be 1..64 (0 = 8)");
  if (sm.side_window() > 256) return Bad("smoothing.side_window", absl::StrCat(sm.side_window()), "must be 1..256");
  if (sm.side_threshold() > 256) return Bad("smoothing.side_threshold", absl::StrCat(sm.side_threshold()), "must be 1..256");
  if (absl::Status st = CheckOneEuro("smoothing.keypoints", sm.keypoints()); !st.ok()) return st;
  if (absl::Status st = CheckOneEuro("smoothing.pose", sm.pose()); !st.ok()) return st;
  tr.smoothing = !sm.disable();
  if (sm.box_window()) tr.box.window = static_cast<int>(sm.box_window());
  if (sm.side_window()) tr.side.window = static_cast<int>(sm.side_window());
  if (sm.side_threshold()) tr.side.threshold = static_cast<int>(sm.side_threshold());
  ApplyOneEuro(sm.keypoints(), &tr.keypoints);
  ApplyOneEuro(sm.pose(), &tr.pose.translation);
  ApplyOneEuro(sm.pose(), &tr.pose.rotation);
  if (absl::Status st = s->policy.Validate(); !st.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("config.smoothing: ", st.message()));
  }
  auto* es = s->effective.mutable_smoothing();
  es->set_box_window(tr.box.window);
  es->set_side_window(tr.side.window);
  es->set_side_threshold(tr.side.threshold);
  FillOneEuro(tr.keypoints, es->mutable_keypoints());
  FillOneEuro(tr.pose.translation, es->mutable_pose());
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<SessionSetup> ValidateSessionConfig(const v1::SessionConfig& config, const FrameLimits& limits,
                                                   const std::vector<render::CatalogEntry>& catalog,
                                                   bool render_available,
                                                   const core::pipeline::SessionPolicy& base) {
  SessionSetup s;
  s.effective = config;
  s.effective.clear_auth_token();  // never echoed back (SessionAccepted)
  if (absl::Status st = CheckStrings(config); !st.ok()) return st;
  if (absl::Status st = CheckFrameSize(config, limits); !st.ok()) return st;
  if (absl::Status st = SetCamera(config, &s); !st.ok()) return st;
  if (absl::Status st = SetOutputs(&s); !st.ok()) return st;
  if (absl::Status st = SetCatalogShoe(config, catalog, render_available, &s); !st.ok()) return st;
  if (absl::Status st = SetRender(config, limits, &s); !st.ok()) return st;
  if (absl::Status st = SetPolicy(config, base, &s); !st.ok()) return st;
  return s;
}

FrameCheck CheckFrameJpeg(const std::string& jpeg, int w, int h, const FrameLimits& limits) {
  FrameCheck c;
  if (static_cast<int64_t>(jpeg.size()) > limits.max_frame_bytes) {
    c.code = v1::FRAME_TOO_LARGE;
    c.message = absl::StrCat("frame.jpeg is ", jpeg.size(), " bytes: over the server's limit of ", limits.max_frame_bytes);
    return c;
  }
  auto info = ReadJpegHeader(jpeg);
  if (!info.ok()) {
    c.code = v1::FRAME_DECODE_ERROR;
    c.message = std::string(info.status().message());
    return c;
  }
  c.info = *info;
  if (info->width != w || info->height != h) {
    c.code = v1::FRAME_SIZE_MISMATCH;
    c.message = absl::StrCat("frame.jpeg is ", info->width, "x", info->height, ": the session's config says ", w, "x", h,
                             " (config.frame_width x frame_height)");
  } else if (!info->complete) {
    c.code = v1::FRAME_DECODE_ERROR;
    c.message = absl::StrCat("frame.jpeg (", jpeg.size(), " bytes) is truncated: no end-of-image marker");
  }
  return c;
}

}  // namespace vton::server
