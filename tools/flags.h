// What the command-line tools share in parsing their flags with CLI11. Each main builds
// its CLI::App, calls UseToolDefaults and parses with
//
//   try {
//     app.parse(argc, argv);
//   } catch (const CLI::ParseError& e) {
//     return app.exit(e) == 0 ? 0 : 2;  // --help: usage, 0; a bad flag or value: 2
//   }
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <limits>
#include <string>
#include <utility>

namespace vton::tools {

// --help shows each option's default; a flag given twice takes the last value (as the
// tools' hand-written parsers did); wide enough a first column for the long flag names.
inline void UseToolDefaults(CLI::App* app) {
  app->option_defaults()->always_capture_default()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app->get_formatter()->column_width(36);
}

// CLI::ExistingFile and CLI::ExistingDirectory with nothing of their own in --help: the
// options' type names (FILE, DIR, DIR/index.json) already say it.
inline CLI::Validator ExistingFile() { return CLI::Validator(CLI::ExistingFile).description(""); }
inline CLI::Validator ExistingDirectory() { return CLI::Validator(CLI::ExistingDirectory).description(""); }

// An integer from `min` up: CLI::Range to the type's maximum, shown in --help as ">= min".
inline CLI::Validator AtLeast(int min) {
  return CLI::Range(min, std::numeric_limits<int>::max()).description(">= " + std::to_string(min));
}

// A rule on a numeric flag's value that CLI::Range (closed intervals) cannot say: a strict
// bound or a half-open interval. `rule` reads after the value ("> 0", "in [0, 1)"), shows
// in --help, and the error names the flag and the value ("--fps: Value 0 is not > 0"). A
// value that is no number is left to the conversion, whose error names it too.
inline CLI::Validator NumberRule(const std::string& rule, std::function<bool(double)> ok) {
  return CLI::Validator(
      [rule, ok = std::move(ok)](std::string& value) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(value, v)) return {};
        return ok(v) ? std::string() : "Value " + value + " is not " + rule;
      },
      rule);
}

// --inference-backend: the engine that runs the networks (core::inference::Backend).
inline CLI::Option* AddBackendOption(CLI::App* app, std::string* backend) {
  return app->add_option("--inference-backend", *backend, "the engine that runs the networks: xnnpack, or opencv (OpenCV DNN)")
      ->check(CLI::IsMember({"xnnpack", "opencv"}));
}

}  // namespace vton::tools
