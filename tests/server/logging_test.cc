// The server's log formats (logging.h) with spdlog's real default logger writing to a
// stream: every JSON line parses, whatever the message holds.
#include "server/logging.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <sstream>

#include "spdlog/sinks/ostream_sink.h"
#include "spdlog/spdlog.h"

namespace vton::server {
namespace {

class LoggingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(out_);
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("test", sink));
  }
  std::vector<std::string> Lines() {
    spdlog::default_logger()->flush();
    std::vector<std::string> lines;
    std::string line;
    std::istringstream in(out_.str());
    while (std::getline(in, line)) lines.push_back(line);
    return lines;
  }
  std::ostringstream out_;
};

TEST_F(LoggingTest, JsonLinesParseWhateverTheMessageHolds) {
  ASSERT_TRUE(ConfigureLogging("info", "json").ok());
  const std::string nasty = "peer \"ipv4:127.0.0.1:5\" sent C:\\path\ttab\nnewline \x01 end";
  spdlog::info("session {}: {}", "vm-1", nasty);
  spdlog::warn("plain");
  spdlog::debug("below the level: not written");
  const auto lines = Lines();
  ASSERT_EQ(lines.size(), 2u) << out_.str();
  const auto j = nlohmann::json::parse(lines[0]);
  EXPECT_EQ(j["level"], "info");
  EXPECT_EQ(j["logger"], "vton-server");
  EXPECT_EQ(j["msg"], "session vm-1: " + nasty);
  const std::string time = j["time"];
  EXPECT_EQ(time.size(), 24u) << time;  // 2026-12-16T12:00:00.123Z
  EXPECT_EQ(time.back(), 'Z');
  EXPECT_EQ(nlohmann::json::parse(lines[1])["level"], "warning");
}

TEST_F(LoggingTest, JsonLinesStayValidUtf8) {
  ASSERT_TRUE(ConfigureLogging("info", "json").ok());
  spdlog::info("caf\xc3\xa9 \xff\xfe end \xe2\x82");  // valid UTF-8, two stray bytes, a cut sequence
  const auto lines = Lines();
  ASSERT_EQ(lines.size(), 1u);
  const auto j = nlohmann::json::parse(lines[0]);  // throws on invalid UTF-8
  EXPECT_EQ(j["msg"], "caf\xc3\xa9 \xef\xbf\xbd\xef\xbf\xbd end \xef\xbf\xbd\xef\xbf\xbd");
}

TEST_F(LoggingTest, TextIsTheDefaultLook) {
  ASSERT_TRUE(ConfigureLogging("debug", "text").ok());
  spdlog::debug("hello {}", 42);
  const auto lines = Lines();
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_NE(lines[0].find("debug [vton-server] hello 42"), std::string::npos) << lines[0];
}

TEST_F(LoggingTest, BadValuesNameTheFlag) {
  auto s = ConfigureLogging("loud", "text");
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--log-level = 'loud'"), std::string::npos) << s;
  s = ConfigureLogging("info", "xml");
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--log-format = 'xml'"), std::string::npos) << s;
}

}  // namespace
}  // namespace vton::server
