#pragma once

// Starts the real vton-server binary on loopback (any free port) for end-to-end tests,
// reads the ports it prints, and stops it with a signal.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <regex>
#include <string>
#include <thread>
#include <vector>

namespace vton::testing {

class ServerProcess {
 public:
  // Extra flags after --listen 127.0.0.1:0 --metrics-listen 127.0.0.1:0 --web-listen 127.0.0.1:0
  // (and --log-level warn, unless the flags name a level).
  explicit ServerProcess(std::vector<std::string> flags) {
    int out[2];
    if (pipe(out) != 0) return;
    std::vector<std::string> args = {VTON_SERVER_BINARY, "--listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0",
                                     "--web-listen", "127.0.0.1:0"};
    if (std::find(flags.begin(), flags.end(), "--log-level") == flags.end()) {
      args.insert(args.end(), {"--log-level", "warn"});
    }
    args.insert(args.end(), flags.begin(), flags.end());
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      close(out[1]);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
    out_ = fdopen(out[0], "r");
    // Wait for the address lines (the models load in well under a second).
    const std::regex grpc_line(R"(listening on 127\.0\.0\.1:(\d+))"), http_line(R"(metrics on http://127\.0\.0\.1:(\d+))"),
        web_line(R"(try-on page on https?://127\.0\.0\.1:(\d+))");
    char buf[1024];
    while (fgets(buf, sizeof(buf), out_)) {
      const std::string line = buf;
      log_ += line;
      std::smatch m;
      if (std::regex_search(line, m, grpc_line)) port_ = std::stoi(m[1]);
      if (std::regex_search(line, m, http_line)) http_port_ = std::stoi(m[1]);
      if (std::regex_search(line, m, web_line)) web_port_ = std::stoi(m[1]);
      if (line.find("stop with") != std::string::npos) break;
    }
  }
  ~ServerProcess() {
    if (pid_ > 0 && !exited_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (out_) fclose(out_);
  }
  bool ok() const { return port_ > 0; }
  int port() const { return port_; }
  int http_port() const { return http_port_; }
  int web_port() const { return web_port_; }  // the page and the WebSocket sessions
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }
  pid_t pid() const { return pid_; }
  // Sends `sig`, waits for the exit and collects the rest of stdout; the exit status.
  int Stop(int sig = SIGTERM) {
    kill(pid_, sig);
    char buf[1024];
    while (fgets(buf, sizeof(buf), out_)) log_ += buf;
    int status = 0;
    waitpid(pid_, &status, 0);
    exited_ = true;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  const std::string& log() const { return log_; }

 private:
  pid_t pid_ = -1;
  FILE* out_ = nullptr;
  int port_ = 0, http_port_ = 0, web_port_ = 0;
  bool exited_ = false;
  std::string log_;
};

}  // namespace vton::testing
