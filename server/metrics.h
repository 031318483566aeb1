#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace vton::server {

// The server's Prometheus metrics, rendered in the text exposition format (version
// 0.0.4) that /metrics serves. Families are registered once at start; a sample is
// found by its label values and created on first use. Every update is thread-safe
// (gRPC threads, workers and batcher threads all count). Names follow Prometheus'
// conventions: `_total` for counters, base units (seconds) for histograms.
class Metrics {
 public:
  class Counter {
   public:
    void Add(double v = 1.0);
    double value() const { return value_.load(std::memory_order_relaxed); }

   private:
    std::atomic<double> value_{0.0};
  };
  class Gauge {
   public:
    void Set(double v) { value_.store(v, std::memory_order_relaxed); }
    void Add(double v);
    double value() const { return value_.load(std::memory_order_relaxed); }

   private:
    std::atomic<double> value_{0.0};
  };
  class Histogram {
   public:
    explicit Histogram(std::vector<double> bounds);
    void Observe(double v);
    // Cumulative counts per upper bound (the last is +Inf), the sum and the count.
    struct Snapshot {
      std::vector<double> bounds;
      std::vector<uint64_t> cumulative;
      double sum = 0;
      uint64_t count = 0;
    };
    Snapshot Take() const;

   private:
    const std::vector<double> bounds_;
    mutable std::mutex mu_;
    std::vector<uint64_t> counts_;  // per bucket, bounds_.size() + 1
    double sum_ = 0;
    uint64_t count_ = 0;
  };

  using Labels = std::vector<std::pair<std::string, std::string>>;
  // Registers a family (idempotent by name) and returns the sample of these labels.
  Counter* GetCounter(const std::string& name, const std::string& help, const Labels& labels = {});
  Gauge* GetGauge(const std::string& name, const std::string& help, const Labels& labels = {});
  Histogram* GetHistogram(const std::string& name, const std::string& help, const std::vector<double>& bounds,
                          const Labels& labels = {});

  // Every family and sample, in the Prometheus text format.
  std::string RenderText() const;

  // Exponential bucket bounds: start, start * factor, ... (count of them).
  static std::vector<double> ExponentialBuckets(double start, double factor, int count);
  // Latency buckets in seconds, 100 us to ~6.5 s.
  static const std::vector<double>& LatencyBuckets();

 private:
  enum class Type { kCounter, kGauge, kHistogram };
  struct Family {
    Type type;
    std::string help;
    std::vector<double> bounds;
    std::map<Labels, std::unique_ptr<Counter>> counters;
    std::map<Labels, std::unique_ptr<Gauge>> gauges;
    std::map<Labels, std::unique_ptr<Histogram>> histograms;
  };
  Family& FamilyLocked(const std::string& name, Type type, const std::string& help);
  mutable std::mutex mu_;
  std::map<std::string, Family> families_;
};

}  // namespace vton::server
